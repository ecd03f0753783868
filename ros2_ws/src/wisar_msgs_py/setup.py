from setuptools import find_packages, setup

package_name = 'wisar_msgs_py'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    package_data={package_name: ['data/*.yaml', 'data/*.tif', 'data/*.geojson']},
    include_package_data=True,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='WiSAR planner maintainers',
    maintainer_email='maintainers@wisar.invalid',
    description='Shared plain types (scenario, terrain grid, trajectories, events), topic names, QoS profiles, frame ids and conversions to standard ROS 2 messages for the WiSAR planner.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'wisar_ros2 = wisar_msgs_py.ros2cli:main',
        ],
    },
)
