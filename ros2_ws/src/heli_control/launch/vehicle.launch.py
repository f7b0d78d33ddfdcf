"""One vehicle in a namespace of its own: the graph of sil.launch.py, /clock remapped into it.

Two launches fly two vehicles side by side on one ROS domain, each stepping on its own clock:

    ros2 launch heli_control vehicle.launch.py namespace:=heli1 seed:=1
    ros2 launch heli_control vehicle.launch.py namespace:=heli2 seed:=2 controller:=bsmc

Every other argument is sil.launch.py's (``--show-args`` lists them); results go to
runs/<mode>-<controller>-seed<N>-<namespace> unless ``out`` says otherwise.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration


def generate_launch_description():
    """The namespace argument, then sil.launch.py with it."""
    sil = os.path.join(get_package_share_directory('heli_control'), 'launch', 'sil.launch.py')
    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='heli1',
            description='ROS namespace of this vehicle: its nodes, topics and /clock'),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(sil),
            launch_arguments={'namespace': LaunchConfiguration('namespace')}.items()),
    ])
