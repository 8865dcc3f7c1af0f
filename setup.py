"""ament_python package definition for auv_planner_ros."""
from glob import glob
import importlib.util
import os

from setuptools import find_packages, setup

PACKAGE = 'auv_planner_ros'
REGISTRY_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), PACKAGE, 'core',
                             'planners', 'registry.py')


def planner_nodes() -> list[str]:
    """One console script per planner node (`<planner>_planner`, the hybrid's `hybrid_planner`),
    from the planner registry. The registry file is read by path: importing the package would
    need numpy and numba at build time."""
    spec = importlib.util.spec_from_file_location('_auv_planner_registry', REGISTRY_FILE)
    registry = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(registry)
    return [f'{e.executable} = {PACKAGE}.ros.{e.entry_point}' for e in registry.REGISTRY]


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
            'map_publisher = auv_planner_ros.ros.map_publisher:main',
            'recorder = auv_planner_ros.ros.recorder:main',
            'replay = auv_planner_ros.ros.replay:main',
            'demo = auv_planner_ros.ros.demo:main',
        ] + planner_nodes(),
    },
)
