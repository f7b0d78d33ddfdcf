"""What the plant node does to a command before it flies: decode, gate, faults, servos, limits.

A command is decoded, then passed through the plant's command gate
(:class:`heli_sim.physics.command_gate.CommandGate`: a refused command is counted on the node's
health and the last valid one keeps flying); what flies goes through the injected command-link and
actuator faults, the servos (:class:`heli_sim.physics.servos.ServoModel`), then the actuator
limits, each clamped channel reported once.
"""

from __future__ import annotations

import json

import numpy as np

from heli_msgs_py.runtime.health import NodeHealth
from heli_msgs_py.wire import codecs, topics
from heli_sim.physics.command_gate import CommandGate
from heli_sim.physics.faults import FaultInjector
from heli_sim.physics.servos import ServoModel


class CommandPath:
    """Decodes, gates and actuates the plant's commands; counts what it refuses and clamps."""

    def __init__(self, faults: FaultInjector, limits: np.ndarray | None, health: NodeHealth,
                 logger, servos: ServoModel) -> None:
        self.faults = faults
        self.servos = servos
        self.gate = CommandGate(limits)
        self.health = health
        self.logger = logger

    @property
    def clamped(self) -> dict[str, int]:
        """Commands clamped to the actuator limits, per channel."""
        return self.gate.clamped

    def decode(self, msg, hold_at_ns: int | None = None):
        """(stamp, u) of a command, or None if it is refused (counted, logged). A refused command
        stamped ``hold_at_ns`` gives the last valid command instead."""
        try:
            stamp, u = codecs.decode_command(msg)
        except codecs.MessageError as exc:
            self.health.reject(topics.COMMAND, str(exc))
            return None
        flies, bad = self.gate.admit(u)
        if bad:
            self.health.reject(topics.COMMAND, bad)
            return (stamp, flies) if stamp == hold_at_ns else None
        return stamp, flies

    def actuate(self, t: float, u: np.ndarray) -> np.ndarray:
        """Command-link and actuator faults, the servos, then the actuator limits (counted,
        reported once per channel)."""
        u = self.servos.step(self.faults.actuate(t, u))
        before = set(self.clamped)
        u = self.gate.clamp(u)
        for name in set(self.clamped) - before:
            self.logger.warn(f"command {name} clamped to the actuator limit "
                             f"(first at t={t:.3f} s)")
        self.health.set(commands_clamped=json.dumps(self.clamped))
        return u
