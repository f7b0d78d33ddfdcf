"""heli_sim.nodes: the plant node (``ros2 run heli_sim plant``) and its parameters."""
