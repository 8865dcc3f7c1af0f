"""ament_python package definition for auv_planner_ros."""
from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'auv_planner_ros'

# One executable per planner node, named `<planner>_planner`; the hybrid is `hybrid_planner`.
BASELINES = (
    'st_transformer', 'apf', 'apf_astar', 'theta_star_apf', 'theta_star',
    'ga', 'pso', 'bco', 'rrt_star', 'aco', 'astar', 'dijkstra',
)


def data_files():
    files = [
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', sorted(glob('config/*.yaml'))),
        (f'share/{PACKAGE}/msg_docs', sorted(glob('msg_docs/*.md'))),
    ]
    return [(dest, srcs) for dest, srcs in files if srcs]


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['data/*', 'data/**/*']},
    include_package_data=True,
    data_files=data_files(),
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='auv_planner_ros developers',
    maintainer_email='auv-planner-ros@example.org',
    description='AUV path planning over seabed elevation grids: 13 planners, the hybrid '
                'APF + ST-Transformer as a fixed-rate ROS 2 node, MCAP recording and replay.',
    license='Apache-2.0',
    extras_require={'test': ['pytest', 'rosbags']},
    entry_points={
        'console_scripts': [
            'auv-planner = auv_planner_ros.cli:main',
            'hybrid_planner = auv_planner_ros.ros.hybrid_planner:main',
            'map_publisher = auv_planner_ros.ros.map_publisher:main',
            'recorder = auv_planner_ros.ros.recorder:main',
            'replay = auv_planner_ros.ros.replay:main',
            'demo = auv_planner_ros.ros.demo:main',
        ] + [
            f'{name}_planner = auv_planner_ros.ros.baseline_planner:main_{name}'
            for name in BASELINES
        ],
    },
)
