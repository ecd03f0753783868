from setuptools import find_packages, setup

package_name = 'wisar_agents'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    package_data={package_name: ['data/*.yaml']},
    include_package_data=True,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='WiSAR planner maintainers',
    maintainer_email='maintainers@wisar.invalid',
    description='UAV and UGV behaviours (search, track, intercept, identify, return) and their ROS 2 nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'uav_node = wisar_agents.uav_node:main',
            'ugv_node = wisar_agents.ugv_node:main',
            'vehicle_container = wisar_agents.container:main',
        ],
    },
)
