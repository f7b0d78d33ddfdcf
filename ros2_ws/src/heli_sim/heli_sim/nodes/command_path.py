"""What the plant does to a command before it flies: checks, faults, actuator limits.

A command is decoded and checked (:func:`heli_sim.physics.safety.command_problem`); a refused one
is counted on the node's health and the plant keeps the last valid command. What passes goes
through the injected command-link and actuator faults, then the actuator limits, each clamped
channel reported once.
"""

from __future__ import annotations

import json

import numpy as np

from heli_msgs_py.runtime.health import NodeHealth
from heli_msgs_py.wire import codecs, topics
from heli_sim.physics.faults import FaultInjector, clamp_to_limits
from heli_sim.physics.safety import command_problem


class CommandPath:
    """Decodes, checks and actuates the plant's commands; counts what it refuses and clamps."""

    def __init__(self, faults: FaultInjector, limits: np.ndarray | None, health: NodeHealth,
                 logger) -> None:
        self.faults = faults
        self.limits = limits
        self.health = health
        self.logger = logger
        #: Commands clamped to the actuator limits, per channel.
        self.clamped: dict[str, int] = {}
        #: The last command that passed the checks (trim before the first one).
        self.u_valid = np.zeros(4)

    def decode(self, msg, hold_at_ns: int | None = None):
        """(stamp, u) of a command, or None if it is refused (counted, logged). A refused command
        stamped ``hold_at_ns`` gives the last valid command instead."""
        try:
            stamp, u = codecs.decode_command(msg)
        except codecs.MessageError as exc:
            self.health.reject(topics.COMMAND, str(exc))
            return None
        bad = command_problem(u)
        if bad:
            self.health.reject(topics.COMMAND, bad)
            return (stamp, self.u_valid) if stamp == hold_at_ns else None
        self.u_valid = u
        return stamp, u

    def actuate(self, t: float, u: np.ndarray) -> np.ndarray:
        """Command-link and actuator faults, then the actuator limits (counted, reported once
        per channel)."""
        u = self.faults.actuate(t, u)
        before = set(self.clamped)
        u = clamp_to_limits(u, self.limits, self.clamped)
        for name in set(self.clamped) - before:
            self.logger.warn(f"command {name} clamped to the actuator limit "
                             f"(first at t={t:.3f} s)")
        self.health.set(commands_clamped=json.dumps(self.clamped))
        return u
