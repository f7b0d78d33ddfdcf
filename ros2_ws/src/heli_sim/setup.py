"""ament_python package definition for heli_sim (also pip-installable with -e)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'heli_sim'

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
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='heli_sil developers',
    maintainer_email='dev@example.invalid',
    description=('Helicopter plant model, disturbances and integrator for software-in-the-loop '
                 'simulation.'),
    license='MIT',
    entry_points={
        'console_scripts': [
            'plant = heli_sim.executables:plant',
        ],
    },
)
