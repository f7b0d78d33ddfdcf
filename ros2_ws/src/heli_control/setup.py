"""ament_python package definition for heli_control (also pip-installable with -e)."""

from glob import glob
import os

from setuptools import find_packages, setup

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
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', _rel_glob('config/*.yaml')),
        ('share/' + package_name + '/launch', _rel_glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='heli_sil developers',
    maintainer_email='dev@example.invalid',
    description='Helicopter flight controllers (DOBC, BSMC) and the offline SIL runner.',
    license='MIT',
    entry_points={
        'console_scripts': [
            'offline_sim = heli_control.tools.offline_sim:main',
            'observer = heli_control.nodes.observer:main',
            'trajectory = heli_control.nodes.trajectory:main',
            'controller = heli_control.nodes.controller:main',
            'monitor = heli_control.nodes.monitor:main',
            'launch_sil = heli_control.tools.launch_sil:main',
            'recorder = heli_control.nodes.recorder:main',
            'player = heli_control.nodes.player:main',
            'heli_bag = heli_control.tools.heli_bag:main',
            'heli_analyze = heli_control.tools.heli_analyze:main',
            'visualization = heli_control.nodes.visualization:main',
            'foxglove_bridge = heli_control.nodes.foxglove_bridge:main',
        ],
    },
)
