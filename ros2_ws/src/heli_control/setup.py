"""ament_python package definition for heli_control (also pip-installable with -e)."""

import os
from glob import glob

from setuptools import setup

package_name = 'heli_control'

_here = os.path.dirname(os.path.abspath(__file__))


def _rel_glob(pattern):
    """Glob relative to this file's directory; return paths relative to it."""
    return sorted(
        os.path.relpath(p, _here) for p in glob(os.path.join(_here, pattern))
    )


setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', _rel_glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='heli_sil developers',
    maintainer_email='dev@example.invalid',
    description='Helicopter flight controllers (DOBC, BSMC) and the offline SIL runner.',
    license='MIT',
    entry_points={
        'console_scripts': [
            'offline_sim = heli_control.offline_cli:main',
            'observer = heli_control.observer_node:main',
            'trajectory = heli_control.trajectory_node:main',
            'controller = heli_control.controller_node:main',
            'monitor = heli_control.monitor_node:main',
            'launch_sil = heli_control.launcher:main',
            'recorder = heli_control.recorder_node:main',
            'player = heli_control.player_node:main',
            'heli_bag = heli_control.bag_io:main',
            'heli_analyze = heli_control.analysis:main',
            'visualization = heli_control.visualization_node:main',
        ],
    },
)
