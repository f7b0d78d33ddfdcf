"""heli_msgs_py: the conventions every node shares (wire formats, topics, frames, parameters)
and the runtime of a node (parameter declaration, health, timing loops)."""
