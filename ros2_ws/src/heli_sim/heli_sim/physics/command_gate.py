"""What the plant flies when it is sent a command: one rule for the plant node, the observer's
model of the input and every offline engine.

A command that is not a blade pitch (a non-finite entry, or one beyond
:data:`~heli_sim.physics.safety.MAX_ABS_COMMAND_RAD`) is refused and the last valid command
keeps flying, trim (zeros) before the first; what flies is then held to the plant's actuator
limits when they are on (``plant.actuator_limits_enabled``). The rules are written once on
columns (:mod:`heli_sim.numerics.columns`): floats for the nodes and the Python loop, (N,) arrays
for the batch, symbols for the compiled loop. :class:`CommandGate` is the one-vehicle state the
nodes and the Python loop keep (the last valid command, what was refused, with the reason).
"""

from __future__ import annotations

import numpy as np

from heli_msgs_py.wire.frames import INPUT_NAMES
from heli_sim.numerics.columns import SCALAR
from heli_sim.physics.safety import MAX_ABS_COMMAND_RAD, command_problem


def accepted_columns(xp, u):
    """True where the command u (4 columns) may reach the rotor: every entry finite and within
    ±MAX_ABS_COMMAND_RAD."""
    ok = xp.isfinite(u[0]) & (xp.abs(u[0]) <= MAX_ABS_COMMAND_RAD)
    for v in u[1:]:
        ok = ok & xp.isfinite(v) & (xp.abs(v) <= MAX_ABS_COMMAND_RAD)
    return ok


def gate_columns(xp, u, u_valid):
    """(what flies, accepted): u where it is accepted, else the last valid command ``u_valid``.
    What flies is the next sample's ``u_valid``."""
    ok = accepted_columns(xp, u)
    return [xp.where(ok, a, b) for a, b in zip(u, u_valid)], ok


def clamp_columns(xp, u, limits):
    """(u held to ±limits per channel, clamped per channel): ``limits`` 4 columns (rad), +inf
    where a channel has none (the clamp then gives u's own bits)."""
    held = [xp.clip(v, -lim, lim) for v, lim in zip(u, limits)]
    return held, [(v < -lim) | (v > lim) for v, lim in zip(u, limits)]


class CommandGate:
    """One vehicle's gate on scalars: the last valid command (trim before the first), the
    commands refused and the channels clamped to the actuator limits, counted."""

    def __init__(self, limits: np.ndarray | None = None) -> None:
        #: The actuator limits (4,), or None when off.
        self.limits = None if limits is None else [float(v) for v in limits]
        #: The last command that passed (what flies while commands are refused).
        self.u_valid = np.zeros(4)
        #: Commands refused so far; samples clamped per channel name.
        self.refused = 0
        self.clamped: dict[str, int] = {}

    def admit(self, u: np.ndarray) -> tuple[np.ndarray, str | None]:
        """(what flies, why u was refused or None); a refused command leaves the last valid one
        in place."""
        applied, ok = gate_columns(SCALAR, u.tolist(), self.u_valid.tolist())
        self.u_valid = np.array(applied)
        if ok:
            return self.u_valid, None
        self.refused += 1
        return self.u_valid, command_problem(u)

    def clamp(self, u: np.ndarray) -> np.ndarray:
        """u held to the actuator limits (u itself when they are off), each clamped channel
        counted."""
        if self.limits is None:
            return u
        held, hit = clamp_columns(SCALAR, u.tolist(), self.limits)
        for name, h in zip(INPUT_NAMES, hit):
            if h:
                self.clamped[name] = self.clamped.get(name, 0) + 1
        return np.array(held)
