"""heli_msgs_py.runtime: what every node does at run time (declaring parameters from the YAML
defaults, health on diagnostics, periodic loops, jitter statistics, clean start and stop)."""
