<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_sim</name>
  <version>0.1.0</version>
  <description>Helicopter plant model, disturbances and integrator for software-in-the-loop simulation.</description>
  <maintainer email="dev@example.invalid">heli_sil developers</maintainer>
  <license>MIT</license>

  <exec_depend>heli_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <!-- the plant's /tf; tf2_msgs is not on PyPI: scripts/build_tf2_msgs.sh builds it into the
       venv (without it the plant publishes no /tf) -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>  <!-- heli_sim.numerics.column_compiler (the compiled offline loop) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
