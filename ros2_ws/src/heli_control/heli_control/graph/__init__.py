"""The node graph as operating-system processes: commands, scheduling, DDS environment,
stopping."""
