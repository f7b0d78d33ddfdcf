"""External setpoints → a reference the DOBC can fly (core, no ROS).

A setpoint from another stack (a pose, a list of waypoints, a timed
trajectory; see :mod:`heli_msgs_py.wire.codecs` for the wire side) becomes a
:class:`PlannedTrajectory`: a chain of segments, one per waypoint, each a
degree-9 polynomial per axis (x, y, z, ψ, NED) that matches position and its
first four derivatives at both ends. So the plan

* starts exactly at the running reference's state at the replanning time t0
  (value, velocity, acceleration, jerk, snap of every axis: no jump, C⁴ in
  x, y as Assumption 4 asks, and more than the C² needed in z and ψ), which is
  how a new setpoint pre-empts the old plan smoothly;
* ends each segment in the state the waypoint asks (at rest unless a timed
  trajectory gives a velocity/acceleration), and always at rest at the last one;
* respects :class:`SetpointLimits` (speed, vertical speed, acceleration, thrust
  tilt, yaw rate), each checked on a dense sample of the segment.

Segment duration (documented in the README): the rest-to-rest degree-9
profile over a distance D in a time T peaks at 315/128·D/T in speed and
``PEAK_ACC``·D/T² in acceleration (the smootherstep of
:func:`heli_control.control.trajectories.smootherstep`), so the first candidate is

    T = max(min_segment_s, requested time,
            [2.461 D/v_max, 2.461 |Δz|/v_z,max,
             √(9.372 D/a_max), 2.461 |Δψ|/ψ̇_max] / margin)

with a_max the smaller of the acceleration limit and g·tan(tilt limit). A
moving start state adds its own velocity/acceleration terms, so each
candidate is checked by sampling and T grows by 15 % until every limit holds
(at ``DESIGN_MARGIN`` of the limit, so a denser sample still finds it within).
From a moving start (pre-emption), if no single segment up to
``DIRECT_STRETCH`` × the first candidate does, a short segment first brings
acceleration, jerk and snap to zero (:func:`settle_segment`): in a long
degree-9 segment they weigh on the velocity as T, T², T³, while the start
velocity's weight stays <= 1. If no duration up to ``MAX_STRETCH`` × the first
candidate satisfies the limits (a start state already beyond them, e.g.
pre-empting the 12 m/s slalom), the least-violating duration is kept and the
plan says so (``within_limits``).

Tilt: the thrust must supply m(a - g e₃) (NED), so the required tilt from
vertical is atan2(|a_xy|, g - a_z) (the feasibility check of the closed loop
uses the same relation).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
import math
from typing import Any, Mapping, Sequence

import numpy as np

from heli_control.control.parameters import CONTROLLER
from heli_control.control.trajectories import (
    MAX_ORDER,
    Trajectory,
    _horner,
    _poly_derivative_coeffs,
)

G = 9.81
ORDER = MAX_ORDER + 1          # boundary conditions per end: value and 4 derivatives
DEGREE = 2 * ORDER - 1         # 9
PEAK_SPEED = 315.0 / 128.0     # max σ' of the degree-9 rest-to-rest profile
PEAK_ACC = 9.371976            # max |σ''| of it
DESIGN_MARGIN = 0.98           # plan to 98 % of each limit
# A plan whose sampled peaks stay below this fraction of the limits is within them.
ACCEPT = 0.999
GROWTH = 1.15                  # duration step while a limit is exceeded
MAX_STRETCH = 200.0            # give up growing T beyond this factor of the first candidate
N_CHECK = 257                  # samples per segment for the limit check
# From a moving start, one segment straight to the goal if this stretch suffices.
DIRECT_STRETCH = 4.0
SETTLE_STEPS = 12             # settle durations tried: min_segment_s · 1.25^k, k < SETTLE_STEPS


_LIMITS = CONTROLLER.defaults("setpoints.")


@dataclass(frozen=True)
class SetpointLimits:
    """Limits the planner keeps (``setpoints.*`` of the controller's schema)."""

    max_speed_m_s: float = _LIMITS["max_speed_m_s"]
    max_vertical_speed_m_s: float = _LIMITS["max_vertical_speed_m_s"]
    max_acceleration_m_s2: float = _LIMITS["max_acceleration_m_s2"]
    max_tilt_rad: float = _LIMITS["max_tilt_rad"]
    max_yaw_rate_rad_s: float = _LIMITS["max_yaw_rate_rad_s"]
    min_segment_s: float = _LIMITS["min_segment_s"]

    def __post_init__(self) -> None:
        for name in _LIMITS:
            CONTROLLER["setpoints." + name].check(getattr(self, name))

    @property
    def horizontal_acceleration_m_s2(self) -> float:
        """The smaller of the acceleration limit and the acceleration the tilt limit allows in
        level flight."""
        return min(self.max_acceleration_m_s2, G * math.tan(self.max_tilt_rad))

    NAMES = tuple(_LIMITS)

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> "SetpointLimits":
        """From flattened parameters (``setpoints.*``; other names are ignored), each
        checked."""
        return cls(**CONTROLLER.checked(params, "setpoints."))


@dataclass(frozen=True)
class Waypoint:
    """A goal in the core's NED frame (m, rad).

    ``yaw`` None keeps the heading the vehicle has there. ``time_s`` (timed
    trajectories) is the desired arrival, relative to the plan's time origin;
    the planner arrives later if the limits need it. ``vel``/``acc``/``yaw_rate``
    are the state to pass the waypoint with (default rest; the last waypoint is
    always reached at rest).
    """

    pos: tuple[float, float, float]
    yaw: float | None = None
    time_s: float | None = None
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acc: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rate: float = 0.0
    yaw_acc: float = 0.0


def wrap_angle(a: float) -> float:
    """a in (-π, π]."""
    w = math.fmod(a + math.pi, 2 * math.pi)
    if w <= 0.0:
        w += 2 * math.pi
    return w - math.pi


# ---------------------------------------------------------------------------
# The degree-9 two-point Hermite interpolant in s ∈ [0, 1].
def _hermite_matrix() -> np.ndarray:
    m = np.zeros((2 * ORDER, DEGREE + 1))
    for k in range(ORDER):
        m[k, k] = math.factorial(k)                                          # p^(k)(0)
        for j in range(k, DEGREE + 1):
            m[ORDER + k, j] = math.factorial(j) / math.factorial(j - k)      # p^(k)(1)
    return m


_HERMITE_INV = np.linalg.inv(_hermite_matrix())
_S_CHECK = np.linspace(0.0, 1.0, N_CHECK)


def _vander_derivative(s: np.ndarray, k: int) -> np.ndarray:
    """Rows: d^k/ds^k of [1, s, ..., s^9] at each s."""
    out = np.zeros((len(s), DEGREE + 1))
    for j in range(k, DEGREE + 1):
        out[:, j] = math.factorial(j) / math.factorial(j - k) * s ** (j - k)
    return out


_V1 = _vander_derivative(_S_CHECK, 1)
_V2 = _vander_derivative(_S_CHECK, 2)


def _coefficients(start: np.ndarray, end: np.ndarray, duration: float) -> np.ndarray:
    """(10, 4) low-first coefficients in s of the segment from ``start`` to ``end`` ((5, 4)
    derivative stacks in t)."""
    scale = duration ** np.arange(ORDER)[:, None]          # d^k/ds^k = T^k d^k/dt^k
    return _HERMITE_INV @ np.vstack([start * scale, end * scale])


def segment_peaks(coeffs: np.ndarray, duration: float) -> dict[str, float]:
    """Sampled peaks of one segment: speed, vertical speed, acceleration, tilt, yaw rate."""
    vel = _V1 @ coeffs / duration
    acc = _V2 @ coeffs / duration ** 2
    lift = G - acc[:, 2]
    tilt = np.where(lift > 0,
                    np.arctan2(np.hypot(acc[:, 0], acc[:, 1]), np.maximum(lift, 1e-12)),
                    math.pi)
    return {"speed": float(np.max(np.linalg.norm(vel[:, :3], axis=1))),
            "vertical_speed": float(np.max(np.abs(vel[:, 2]))),
            "acceleration": float(np.max(np.linalg.norm(acc[:, :3], axis=1))),
            "tilt": float(np.max(tilt)),
            "yaw_rate": float(np.max(np.abs(vel[:, 3])))}


def _violation(peaks: dict[str, float], lim: SetpointLimits) -> float:
    """max(peak / limit): <= 1 within the limits."""
    return max(peaks["speed"] / lim.max_speed_m_s,
               peaks["vertical_speed"] / lim.max_vertical_speed_m_s,
               peaks["acceleration"] / lim.max_acceleration_m_s2,
               peaks["tilt"] / lim.max_tilt_rad,
               peaks["yaw_rate"] / lim.max_yaw_rate_rad_s)


def first_duration(start: np.ndarray, end: np.ndarray, lim: SetpointLimits) -> float:
    """The rest-to-rest estimate of the module docstring."""
    d = float(np.linalg.norm(end[0, :3] - start[0, :3]))
    dz = abs(float(end[0, 2] - start[0, 2]))
    dpsi = abs(float(end[0, 3] - start[0, 3]))
    return max(lim.min_segment_s,
               PEAK_SPEED * d / lim.max_speed_m_s / DESIGN_MARGIN,
               PEAK_SPEED * dz / lim.max_vertical_speed_m_s / DESIGN_MARGIN,
               math.sqrt(PEAK_ACC * d / lim.horizontal_acceleration_m_s2 / DESIGN_MARGIN),
               PEAK_SPEED * dpsi / lim.max_yaw_rate_rad_s / DESIGN_MARGIN)


def choose_duration(start: np.ndarray, end: np.ndarray, lim: SetpointLimits,
                    at_least_s: float = 0.0, max_stretch: float = MAX_STRETCH,
                    first_s: float | None = None) -> tuple[float, np.ndarray, float]:
    """(duration, coefficients, violation ratio) of the shortest sampled-feasible segment (see
    the module docstring)."""
    t = max(first_duration(start, end, lim) if first_s is None else first_s, at_least_s)
    t_max = t * max_stretch
    best = None
    while t <= t_max:
        c = _coefficients(start, end, t)
        v = _violation(segment_peaks(c, t), lim)
        if best is None or v < best[2]:
            best = (t, c, v)
        if v <= DESIGN_MARGIN * (1 + 1e-9):
            return t, c, v
        t *= GROWTH
    return best


@dataclass
class Segment:
    """One planned piece of the reference: a polynomial per axis over
    [t_start, t_start + duration]."""

    t_start: float
    duration: float
    coeffs: np.ndarray          # (10, 4), low-first in s
    violation: float            # max peak/limit ratio (<= DESIGN_MARGIN: within the limits)
    polys: list = field(default_factory=list)

    def __post_init__(self) -> None:
        # high-first coefficient lists and their derivatives, for the float evaluation of
        # trajectories.py
        self.polys = [_poly_derivative_coeffs(self.coeffs[::-1, axis].tolist())
                      for axis in range(4)]

    @property
    def t_end(self) -> float:
        return self.t_start + self.duration

    def derivatives(self, t: float) -> np.ndarray:
        s = min(max((t - self.t_start) / self.duration, 0.0), 1.0)
        inv = 1.0 / self.duration
        out = np.empty((ORDER, 4))
        for axis, polys in enumerate(self.polys):
            for k, p in enumerate(polys):
                out[k, axis] = _horner(p, s) * inv ** k
        return out


class PlannedTrajectory(Trajectory):
    """Segments in time order; before the first it gives the start state, after the last the
    final rest state."""

    def __init__(self, segments: Sequence[Segment], start_state: np.ndarray):
        if not segments:
            raise ValueError("a plan needs at least one segment")
        self.segments = list(segments)
        self.start_state = np.array(start_state, dtype=float)
        self._starts = [s.t_start for s in self.segments]
        self.final_state = self.segments[-1].derivatives(self.segments[-1].t_end)
        self.final_state[1:] = 0.0

    @property
    def t_start(self) -> float:
        return self.segments[0].t_start

    @property
    def t_end(self) -> float:
        return self.segments[-1].t_end

    @property
    def within_limits(self) -> bool:
        """Every sampled peak within its limit.

        The planner aims at DESIGN_MARGIN; a settle segment from a start at that margin may pass
        it by a little, still within the limit; ACCEPT keeps room for the sampling.
        """
        return all(s.violation <= ACCEPT for s in self.segments)

    @property
    def arrival_times(self) -> list[float]:
        return [s.t_end for s in self.segments]

    def derivatives(self, t: float) -> np.ndarray:
        if t <= self.t_start:
            return self.start_state.copy()
        if t >= self.t_end:
            return self.final_state.copy()
        i = bisect.bisect_right(self._starts, t) - 1
        return self.segments[i].derivatives(t)


def settled_state(state: np.ndarray, duration: float,
                  lim: SetpointLimits | None = None) -> np.ndarray:
    """Where ``state`` gets in ``duration`` if its acceleration ramps linearly to 0 (jerk and
    snap dropped).

    Velocity v + a τ/2 (scaled down to DESIGN_MARGIN of the speed limits if ``lim`` is given),
    position p + τ (v + 2 v_end)/3 (= p + v τ + a τ²/3 without the scaling), at zero
    acceleration, jerk and snap.
    """
    end = np.zeros((ORDER, 4))
    v_end = state[1] + state[2] * duration / 2
    if lim is not None:
        scale = min(1.0,
                    DESIGN_MARGIN * lim.max_speed_m_s
                    / max(float(np.linalg.norm(v_end[:3])), 1e-12),
                    DESIGN_MARGIN * lim.max_vertical_speed_m_s
                    / max(abs(float(v_end[2])), 1e-12))
        v_end[:3] *= scale
        yaw_scale = DESIGN_MARGIN * lim.max_yaw_rate_rad_s / max(abs(float(v_end[3])), 1e-12)
        v_end[3] *= min(1.0, yaw_scale)
    end[1] = v_end
    end[0] = state[0] + duration * (state[1] + 2 * v_end) / 3
    return end


def settle_segment(t0: float, state: np.ndarray,
                   lim: SetpointLimits) -> tuple[Segment, np.ndarray]:
    """A short segment that brings acceleration, jerk and snap of a moving start to zero,
    keeping its velocity (shortest sampled-feasible duration among min_segment_s · 1.25^k,
    else the least violating); and its end state.

    Why: a single long degree-9 segment carries the start's acceleration, jerk and snap with
    weights that grow as T, T², T³ in velocity; after settling, the next segment's start has
    only a velocity, whose weight stays <= 1 for any T (max of the velocity basis), so a long
    enough segment meets the limits.
    """
    best = None
    for tau in (lim.min_segment_s * 1.25 ** k for k in range(SETTLE_STEPS)):
        end = settled_state(state, tau, lim)
        c = _coefficients(state, end, tau)
        v = _violation(segment_peaks(c, tau), lim)
        if best is None or v < best[2]:
            best = (tau, c, v, end)
        if v <= DESIGN_MARGIN * (1 + 1e-9):
            break
    tau, c, v, end = best
    return Segment(t0, tau, c, v), end


def plan(t0: float, start_state: np.ndarray, waypoints: Sequence[Waypoint],
         limits: SetpointLimits, time_origin: float | None = None) -> PlannedTrajectory:
    """The plan from ``start_state`` ((5, 4): [x y z ψ] and 4 derivatives, NED) at ``t0``
    through ``waypoints``.

    Headings are unwrapped to the nearest equivalent of the previous one, so the vehicle turns
    the short way. Timed waypoints arrive at ``time_origin`` (default t0) + ``time_s``, or as
    soon after as the limits allow.
    """
    if not waypoints:
        raise ValueError("plan: need at least one waypoint")
    start_state = np.asarray(start_state, dtype=float)
    if start_state.shape != (ORDER, 4) or not np.all(np.isfinite(start_state)):
        raise ValueError(f"plan: start state must be a finite ({ORDER}, 4) array")
    origin = t0 if time_origin is None else float(time_origin)
    state, t, segments = start_state, float(t0), []
    for i, wp in enumerate(waypoints):
        last = i == len(waypoints) - 1
        end = np.zeros((ORDER, 4))
        end[0, :3] = wp.pos
        end[0, 3] = (state[0, 3] if wp.yaw is None
                     else state[0, 3] + wrap_angle(wp.yaw - state[0, 3]))
        if not last:
            end[1, :3], end[2, :3] = wp.vel, wp.acc
            end[1, 3], end[2, 3] = wp.yaw_rate, wp.yaw_acc
        if not np.all(np.isfinite(end)):
            raise ValueError(f"plan: waypoint {i} is not finite")
        at_least = 0.0 if wp.time_s is None else origin + wp.time_s - t
        direct = None
        if i == 0 and np.any(np.abs(state[1:]) > 1e-12):
            direct = choose_duration(state, end, limits, at_least, DIRECT_STRETCH)
            # moving start: settle it first (see settle_segment)
            if direct[2] > DESIGN_MARGIN * (1 + 1e-9):
                settle, state = settle_segment(t, state, limits)
                segments.append(settle)
                t = settle.t_end
                at_least = 0.0 if wp.time_s is None else origin + wp.time_s - t
                direct = None
        duration, coeffs, violation = direct or choose_duration(state, end, limits, at_least)
        segments.append(Segment(t, duration, coeffs, violation))
        state, t = end, t + duration
    return PlannedTrajectory(segments, start_state)


class SetpointPlanner:
    """Holds the running reference and replans from it: what the trajectory node keeps between
    setpoints.

    Until the first setpoint the reference is ``initial`` (the built-in scenario).
    """

    def __init__(self, limits: SetpointLimits, initial: Trajectory):
        self.limits = limits
        self.current: Trajectory = initial
        self.plans = 0

    def replan(self, t0: float, waypoints: Sequence[Waypoint],
               time_origin: float | None = None) -> PlannedTrajectory:
        new = plan(t0, self.current.derivatives(t0), waypoints, self.limits, time_origin)
        self.current = new
        self.plans += 1
        return new

    def derivatives(self, t: float) -> np.ndarray:
        return self.current.derivatives(t)

    def sample(self, t: float):
        return self.current.sample(t)

