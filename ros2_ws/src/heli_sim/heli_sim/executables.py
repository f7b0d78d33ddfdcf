"""The plant's entry point: SIGINT and SIGTERM caught from its first instant
(:mod:`heli_msgs_py.runtime.early_stops`), then the node's module imported and run."""

from __future__ import annotations

from heli_msgs_py.runtime import early_stops


def plant() -> int:
    """``ros2 run heli_sim plant``."""
    return early_stops.run("heli_sim.nodes.plant")
