"""ament_python package definition for rsr_ros."""
from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'rsr_ros'


def tree(folder):
    """(install dir, files) pairs for every file below `folder`, keeping sub-folders."""
    pairs = {}
    for path in glob(os.path.join(folder, '**', '*'), recursive=True):
        if os.path.isfile(path):
            target = os.path.join('share', PACKAGE, os.path.dirname(path))
            pairs.setdefault(target, []).append(path)
    return sorted(pairs.items())


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        *tree('config'),
        *tree('strategies'),
        *tree('launch'),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rsr_ros developers',
    maintainer_email='rsr-ros@example.com',
    description='Near-optimal reactive synthesis with runtime information for ROS 2.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'rsr = rsr_ros.apps.cli:main',
            'belief_node = rsr_ros.nodes.belief_node:main',
            'switcher_node = rsr_ros.nodes.switcher_node:main',
            'sim_node = rsr_ros.nodes.sim_node:main',
            'recorder_node = rsr_ros.nodes.recorder_node:main',
            'player_node = rsr_ros.nodes.player_node:main',
        ],
    },
)
