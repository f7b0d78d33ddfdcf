"""ament_python package definition for heli_msgs_py (also pip-installable with -e)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'heli_msgs_py'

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
        ('share/' + package_name + '/config',
            _rel_glob('config/*.yaml') + _rel_glob('config/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='heli_sil developers',
    maintainer_email='dev@example.invalid',
    description='Shared message helpers and parameter-file handling for the heli_sil stack.',
    license='MIT',
    entry_points={
        'console_scripts': [
        ],
    },
)
