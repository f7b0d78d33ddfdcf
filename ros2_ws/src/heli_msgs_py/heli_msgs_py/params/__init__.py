"""heli_msgs_py.params: ROS 2 parameter YAML files read and checked without rclpy, and the
``timing.*`` parameters every node and the offline simulator share."""
