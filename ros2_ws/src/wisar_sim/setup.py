from setuptools import find_packages, setup

package_name = 'wisar_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    package_data={package_name: ['data/*.yaml', 'web/static/*']},
    include_package_data=True,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='WiSAR planner maintainers',
    maintainer_email='maintainers@wisar.invalid',
    description='Ground-truth world, headless mission engine, comparison, sweep and replay tools, the simulated-world ROS 2 node, the recorder node and the live map.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'world_node = wisar_sim.world_node:main',
            'wisar_compare = wisar_sim.compare:main',
            'wisar_sweep = wisar_sim.sweep:main',
            'wisar_replay = wisar_sim.replay:main',
            'wisar_team = wisar_sim.team:main',
            'recorder_node = wisar_sim.recorder_node:main',
            'wisar_watch = wisar_sim.web.server:main',
            'wisar_export = wisar_sim.export:main',
        ],
    },
)
