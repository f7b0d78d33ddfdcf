"""When is the vehicle lost? One definition for the plant node and the offline simulator."""

from __future__ import annotations

import math

import numpy as np

#: Beyond this roll or pitch Assumption 5 is as good as broken: the run ends.
DEFAULT_MAX_TILT_RAD = math.radians(85.0)


def vehicle_lost(x: np.ndarray, max_tilt_rad: float = DEFAULT_MAX_TILT_RAD) -> str | None:
    """The reason the state x (12,) means a lost vehicle, or None."""
    if not np.all(np.isfinite(x)):
        return "non-finite state"
    roll, pitch = abs(float(x[6])), abs(float(x[7]))
    if roll > max_tilt_rad or pitch > max_tilt_rad:
        which = "roll" if roll >= pitch else "pitch"
        return f"|{which}| = {math.degrees(max(roll, pitch)):.1f} deg > {math.degrees(max_tilt_rad):.0f} deg"
    return None
