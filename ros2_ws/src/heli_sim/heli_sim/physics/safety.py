"""When is the vehicle lost? One definition for the plant node and the offline simulator."""

from __future__ import annotations

import math

import numpy as np

from heli_sim.physics.parameters import HELICOPTER

#: Beyond this roll or pitch Assumption 5 is as good as broken: the run ends, and the
#: controller treats Π(Θ) of (3) as singular. The one definition of the 85° limit.
MAX_TILT_RAD = math.radians(85.0)


#: A command beyond this is not a blade pitch (rad): the plant refuses it and keeps the last
#: valid one.
MAX_ABS_COMMAND_RAD = math.pi / 2


def all_finite(values) -> bool:
    """Every entry of a short flat sequence (or 1-D array) finite: math on its floats, which for
    a handful of numbers (a command, a state, once per step in every node) is several times
    quicker than numpy's isfinite and all."""
    return all(map(math.isfinite, values.tolist() if isinstance(values, np.ndarray) else values))


def command_problem(u: np.ndarray) -> str | None:
    """Why the command u (4,) must not reach the rotor (non-finite or out of range), or None."""
    values = np.asarray(u, dtype=float).ravel().tolist()
    if not all_finite(values):
        return "non-finite command"
    worst = max(map(abs, values))
    if worst > MAX_ABS_COMMAND_RAD:
        return f"out of range: |delta| = {worst:.3g} rad > {MAX_ABS_COMMAND_RAD:.3g} rad"
    return None


#: Beyond these the numbers mean nothing any more (the vehicle left the test area):
#: the defaults of ``plant.lost_speed_m_s`` and ``plant.lost_distance_m``.
DEFAULT_MAX_SPEED_M_S: float = HELICOPTER["plant.lost_speed_m_s"].default
DEFAULT_MAX_DISTANCE_M: float = HELICOPTER["plant.lost_distance_m"].default


def vehicle_lost(x: np.ndarray, max_tilt_rad: float = MAX_TILT_RAD,
                 max_speed_m_s: float = DEFAULT_MAX_SPEED_M_S,
                 max_distance_m: float = DEFAULT_MAX_DISTANCE_M) -> str | None:
    """The reason the state x (12,) means a lost vehicle, or None."""
    if not all_finite(np.asarray(x, dtype=float).ravel()):
        return "non-finite state"
    speed = math.sqrt(float(x[3]) ** 2 + float(x[4]) ** 2 + float(x[5]) ** 2)
    if speed > max_speed_m_s:
        return f"speed {speed:.1f} m/s > {max_speed_m_s:g} m/s"
    dist = math.sqrt(float(x[0]) ** 2 + float(x[1]) ** 2 + float(x[2]) ** 2)
    if dist > max_distance_m:
        return f"distance from the origin {dist:.0f} m > {max_distance_m:g} m"
    roll, pitch = abs(float(x[6])), abs(float(x[7]))
    if roll > max_tilt_rad or pitch > max_tilt_rad:
        which = "roll" if roll >= pitch else "pitch"
        return (f"|{which}| = {math.degrees(max(roll, pitch)):.1f} deg > "
                f"{math.degrees(max_tilt_rad):.0f} deg")
    return None
