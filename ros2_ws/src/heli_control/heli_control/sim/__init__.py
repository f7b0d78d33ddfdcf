"""heli_control.sim: the offline engines (Python loop, compiled loop, vectorised batch), the run
configuration, results, metrics, campaigns and studies; no ROS."""
