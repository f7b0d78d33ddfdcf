"""heli_control: the paper's controllers and observers, the offline engines, the ROS nodes, bags
and analysis, and the command-line tools (see docs/architecture.md)."""
