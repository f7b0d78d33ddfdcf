"""heli_control.nodes: one module per ROS node of heli_control, plus the helpers they share."""
