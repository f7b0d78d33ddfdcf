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
            'observer = heli_control.executables:observer',
            'trajectory = heli_control.executables:trajectory',
            'controller = heli_control.executables:controller',
            'estimator = heli_control.executables:estimator',
            'monitor = heli_control.executables:monitor',
            'launch_sil = heli_control.executables:launch_sil',
            'recorder = heli_control.executables:recorder',
            'player = heli_control.executables:player',
            'heli_bag = heli_control.tools.heli_bag:main',
            'heli_analyze = heli_control.tools.heli_analyze:main',
            'visualization = heli_control.executables:visualization',
            'foxglove_bridge = heli_control.executables:foxglove_bridge',
        ],
    },
)
