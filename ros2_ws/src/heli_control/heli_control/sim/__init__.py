"""heli_control.sim: the offline engines (Python loop, compiled loop, vectorised batch), the run
configuration, results, metrics, a campaign's draws and rows, and studies; no ROS."""
