<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_control</name>
  <version>0.1.0</version>
  <description>Helicopter flight controllers (DOBC, BSMC) and the offline SIL runner.</description>
  <maintainer email="dev@example.invalid">heli_sil developers</maintainer>
  <license>MIT</license>

  <exec_depend>heli_sim</exec_depend>
  <exec_depend>heli_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- bags (recorder, player, heli_bag, analysis); rosbags and mcap-ros2-support
       (test readers) come from PyPI: see requirements.txt -->
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <!-- /tf and /tf_static (TFMessage); where no ROS install provides it, scripts/_env.sh builds
       it into the venv (scripts/build_tf2_msgs.sh) -->
  <exec_depend>tf2_msgs</exec_depend>
  <!-- foxglove_bridge: the foxglove-sdk package (its WebSocket server) has no rosdep key;
       it comes from PyPI: see requirements.txt -->
  <!-- launch/sil.launch.py, launch/vehicle.launch.py: ros2 launch heli_control ... -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- tests/test_foxglove_bridge.py: a WebSocket client of the bridge -->
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
