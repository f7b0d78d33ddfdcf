"""Reference trajectories in the paper's world frame (NED), with analytic derivatives.

A trajectory answers, at any time t, position/velocity/acceleration (m, m/s,
m/s²) and yaw/yaw rate/yaw acceleration (rad, rad/s, rad/s²) as a
:class:`ReferenceSample`; :meth:`Trajectory.derivatives` gives the position and
yaw derivatives up to order 4 (jerk, snap), which the tests use to check
smoothness (Assumption 4 asks C⁴ in x, y and C² in z, ψ).

* :class:`PaperSlalom` — eq. (95) exactly as printed. It is only C⁰ in y (the
  slope jumps by π m/s at t = 3 s and 13 s) and C¹ in x (the acceleration jumps
  at 6, 11 and 17 s), and it starts at [0 0 0], 8.3 m from P0.
* :class:`BlendedTrajectory` — joins analytic pieces with C⁴ "smootherstep"
  blends of a chosen width; :func:`smooth_slalom` builds the corrected slalom
  with it, starting at the vehicle's initial state.
* :class:`Hover` — hold a point and a heading.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Sequence

import numpy as np

MAX_ORDER = 4  # derivatives kept: value, 1st ... 4th
SAMPLE_ORDERS = 3  # what a ReferenceSample holds: value, 1st, 2nd


@dataclass
class ReferenceSample:
    """What the controller needs of the reference at one instant (NED, SI units)."""

    t: float
    pos: np.ndarray        # (3,) m
    vel: np.ndarray        # (3,) m/s
    acc: np.ndarray        # (3,) m/s²
    yaw: float             # rad
    yaw_rate: float        # rad/s
    yaw_acc: float         # rad/s²

    def as_array(self) -> np.ndarray:
        """[pos vel acc yaw yaw_rate yaw_acc] (12,)."""
        return np.concatenate([self.pos, self.vel, self.acc,
                               [self.yaw, self.yaw_rate, self.yaw_acc]])

    @classmethod
    def from_array(cls, t: float, a: np.ndarray) -> "ReferenceSample":
        a = np.asarray(a, dtype=float)
        return cls(t, a[0:3].copy(), a[3:6].copy(), a[6:9].copy(),
                   float(a[9]), float(a[10]), float(a[11]))


class Trajectory:
    """Base class: subclasses implement :meth:`derivatives`."""

    def derivatives(self, t: float) -> np.ndarray:
        """(MAX_ORDER+1, 4) array: row k is the k-th time derivative of [x y z ψ]."""
        raise NotImplementedError

    def sample(self, t: float) -> ReferenceSample:
        d = self.derivatives(t, orders=SAMPLE_ORDERS) if self.vectorised else self.derivatives(t)
        return ReferenceSample(t, d[0, :3].copy(), d[1, :3].copy(), d[2, :3].copy(),
                               float(d[0, 3]), float(d[1, 3]), float(d[2, 3]))

    def sample_array(self, ts: np.ndarray) -> np.ndarray:
        """(n, 12): row k is ``sample(ts[k]).as_array()``.

        Trajectories whose derivatives take an array of times (the analytic ones here) evaluate
        all rows at once, with the same arithmetic per entry.
        """
        ts = np.asarray(ts, dtype=float)
        if not self.vectorised:
            return np.array([self.sample(float(t)).as_array() for t in ts]).reshape(len(ts), 12)
        cols = self.derivative_columns(ts, SAMPLE_ORDERS)
        out = np.empty((len(ts), 12))
        for k in range(SAMPLE_ORDERS):     # [pos vel acc] of x y z, then ψ and its two rates
            for i in range(3):
                out[:, 3 * k + i] = cols[i][k]
            out[:, 9 + k] = cols[3][k]
        return out

    def derivative_columns(self, t: np.ndarray, orders: int) -> list[list]:
        """For x, y, z and ψ, the first ``orders`` derivatives at the times ``t`` (arrays, or
        numbers that hold for all): the entries of ``derivatives(t, orders)`` before they are
        stacked (vectorised trajectories)."""
        d = self.derivatives(t, orders)
        return [[d[k, i] for k in range(orders)] for i in range(4)]

    #: derivatives() also takes an array of times (giving (orders, 4, n)) and ``orders``, the
    #: number of derivatives wanted (value first; default all): each as in the full stack.
    vectorised = False


def _index(mask: np.ndarray):
    """Where ``mask`` holds: a slice when that is one run of entries (times in order give one
    run for a piece or a blend: taking such entries copies nothing), else their indices."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return slice(0, 0)
    if idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _within(at, sub):
    """The index into the whole array of entries ``sub`` of the entries ``at`` (both from
    :func:`_index`)."""
    if isinstance(at, slice):
        if isinstance(sub, slice):
            return slice(at.start + sub.start, at.start + sub.stop)
        return at.start + sub
    return at[sub]


# ---------------------------------------------------------------------------
# Analytic pieces: functions (t, orders=MAX_ORDER+1) -> list of the first ``orders``
# derivatives (plain floats: these run several times per control step, where numpy's per-call
# cost dominates; or arrays of times).
Piece = Callable[..., list]


def _poly_derivative_coeffs(coeffs_high_first: Sequence[float]) -> list[list[float]]:
    polys = [[float(c) for c in coeffs_high_first]]
    for _ in range(MAX_ORDER):
        p = polys[-1]
        deg = len(p) - 1
        polys.append([c * (deg - i) for i, c in enumerate(p[:-1])] or [0.0])
    return polys


def _sum(terms):
    """The terms added left to right from 0, for floats and numpy arrays alike (Python 3.12's
    built-in sum() compensates float round-off, so the float path would no longer give the
    bits of the array path)."""
    acc = 0
    for v in terms:
        acc = acc + v
    return acc


def _horner(p: list[float], t: float) -> float:
    acc = 0.0
    for c in p:
        acc = acc * t + c
    return acc


def polynomial_piece(coeffs_high_first: Sequence[float]) -> Piece:
    """A polynomial in t (numpy.polyval order) with exact derivatives."""
    polys = _poly_derivative_coeffs(coeffs_high_first)
    return lambda t, orders=MAX_ORDER + 1: [_horner(p, t) for p in polys[:orders]]


def sine_piece(amplitude: float, omega: float, t0: float) -> Piece:
    """amplitude · sin(omega (t - t0)) with exact derivatives."""
    def f(t: float, orders: int = MAX_ORDER + 1) -> list:
        ph = omega * (t - t0)
        if isinstance(ph, np.ndarray):  # many times at once: numpy's sin/cos give libm's bits
            s, c = np.sin(ph), np.cos(ph)
        else:
            s, c = math.sin(ph), math.cos(ph)
        a = amplitude
        out = [a * s, a * omega * c, -a * omega ** 2 * s]
        if orders > 3:
            out += [-a * omega ** 3 * c, a * omega ** 4 * s]
        return out[:orders]
    return f


def constant_piece(value: float) -> Piece:
    return polynomial_piece([value])


def sum_piece(*pieces: Piece) -> Piece:
    """The sum of pieces (derivatives add)."""
    return lambda t, orders=MAX_ORDER + 1: [_sum(vals)
                                             for vals in zip(*(p(t, orders) for p in pieces))]


# ---------------------------------------------------------------------------
class PaperSlalom(Trajectory):
    """The slalom of eq. (95), piecewise, as printed; ψ_d = 0, z_d = 0."""

    X_PIECES = ((6.0, polynomial_piece([1.0, 0.0, 0.0])),
                (11.0, polynomial_piece([12.0, -36.0])),
                (17.0, polynomial_piece([-1.0, 34.0, -157.0])),
                (math.inf, constant_piece(132.0)))
    Y_PIECES = ((3.0, constant_piece(0.0)),
                (13.0, sine_piece(5.0, math.pi / 5.0, 3.0)),
                (math.inf, constant_piece(0.0)))
    #: Times where (95) changes piece (x: 6, 11, 17 s; y: 3, 13 s).
    BREAKPOINTS_X = (6.0, 11.0, 17.0)
    BREAKPOINTS_Y = (3.0, 13.0)
    vectorised = True

    @staticmethod
    def _eval(pieces, t: float, orders: int) -> list:
        # (95) uses "t <= b" for the left piece.
        if isinstance(t, np.ndarray):   # the first piece whose end is not passed, per entry,
            value = [np.empty(t.shape) for _ in range(orders)]  # each evaluated where it holds
            rest = np.ones(t.shape, dtype=bool)
            for i, (end, f) in enumerate(pieces):
                mine = rest & (t <= end) if i < len(pieces) - 1 else rest
                at = _index(mine)
                rest = rest & ~mine
                for v, fv in zip(value, f(t[at], orders)):
                    v[at] = fv
            return value
        for end, f in pieces:
            if t <= end:
                return f(t, orders)
        raise AssertionError("unreachable")

    def derivative_columns(self, t: np.ndarray, orders: int) -> list[list]:
        zero = [0.0] * orders
        return [self._eval(self.X_PIECES, t, orders), self._eval(self.Y_PIECES, t, orders),
                zero, zero]

    def derivatives(self, t: float, orders: int = MAX_ORDER + 1) -> np.ndarray:
        out = np.zeros((orders, 4, *np.shape(t)))
        out[:, 0] = self._eval(self.X_PIECES, t, orders)
        out[:, 1] = self._eval(self.Y_PIECES, t, orders)
        return out


def smootherstep(s: float, orders: int = MAX_ORDER + 1) -> list[float]:
    """σ(s) = s⁵(126 - 420s + 540s² - 315s³ + 70s⁴) and its first 4 derivatives w.r.t. s.

    σ goes 0 → 1 on [0, 1] with its first four derivatives zero at both ends,
    so a blend built from it is C⁴.
    """
    if isinstance(s, np.ndarray):  # many at once, each entry as the float branches below
        return [np.where(s <= 0.0, 0.0,
                         np.where(s >= 1.0, 1.0 if k == 0 else 0.0, _horner(p, s)))
                for k, p in enumerate(_SMOOTHERSTEP_POLYS[:orders])]
    if s <= 0.0:
        return [0.0] * orders
    if s >= 1.0:
        return [1.0] + [0.0] * (orders - 1)
    return [_horner(p, s) for p in _SMOOTHERSTEP_POLYS[:orders]]


_SMOOTHERSTEP_POLYS = _poly_derivative_coeffs(
    [70.0, -315.0, 540.0, -420.0, 126.0, 0, 0, 0, 0, 0])
_BINOM = [[math.comb(n, k) for k in range(MAX_ORDER + 1)] for n in range(MAX_ORDER + 1)]


def _scaled_smootherstep(s: float, width: float, orders: int = MAX_ORDER + 1) -> list[float]:
    """Derivatives of σ((t - t0)/width + c) with respect to t (the first ``orders``)."""
    sig = smootherstep(s, orders)
    inv = 1.0 / width
    return [v * inv ** k for k, v in enumerate(sig)]


def _blend(a: list[float], b: list[float], sigma: list[float]) -> list[float]:
    """Derivative stack of (1-σ) a + σ b = a + σ (b - a), by the Leibniz rule (as many orders as
    ``sigma`` has)."""
    diff = [bi - ai for ai, bi in zip(a, b)]
    return [a[n] + _sum(_BINOM[n][k] * sigma[k] * diff[n - k] for k in range(n + 1))
            for n in range(len(sigma))]


class BlendedTrajectory(Trajectory):
    """Analytic pieces per axis, joined by C⁴ blends.

    Parameters
    ----------
    axes : list of 4 lists of (switch_time, piece[, width])
        For each of x, y, z, ψ: the first piece with switch_time ignored, then
        each later piece with the time it takes over. Around each switch time
        the two neighbours are blended over ``width`` (default ``width_s``),
        centred.
    width_s : float
        Blend width, s.
    start : (4,) array or None
        If given, the whole reference is blended from this constant [x y z ψ]
        (the vehicle's initial state) into the pieces over [0, start_blend_s].
    """

    def __init__(self, axes, width_s: float, start: np.ndarray | None = None,
                 start_blend_s: float = 4.0):
        if len(axes) != 4:
            raise ValueError("need pieces for x, y, z and yaw")
        if not width_s > 0 or not start_blend_s > 0:
            raise ValueError("blend widths must be > 0")
        self.axes, self.width_s = axes, width_s
        self.start = None if start is None else np.asarray(start, dtype=float)
        self.start_blend_s = start_blend_s

    vectorised = True

    def _axis(self, pieces, t: float, orders: int) -> list[float]:
        if isinstance(t, np.ndarray):
            return self._axis_array(pieces, t, orders)
        value = pieces[0][1](t, orders)
        for entry in pieces[1:]:
            t_switch, piece = entry[0], entry[1]
            width = entry[2] if len(entry) > 2 else self.width_s  # optional per-switch width
            s = (t - t_switch) / width + 0.5
            if s <= 0.0:
                break  # switches are in time order: later ones have not begun
            if s >= 1.0:
                value = piece(t, orders)  # blend complete: the new piece alone
                continue
            value = _blend(value, piece(t, orders), _scaled_smootherstep(s, width, orders))
        return value

    def _axis_array(self, pieces, t: np.ndarray, orders: int) -> list[np.ndarray]:
        """:meth:`_axis` for many times: each entry takes the branch the float code takes; a
        piece is evaluated only at the times it reaches and a blend only inside it (the same
        arithmetic per entry)."""
        value = [np.array(np.broadcast_to(v, t.shape), dtype=float)
                 for v in pieces[0][1](t, orders)]
        live = np.ones(t.shape, dtype=bool)     # not yet stopped by the float code's break
        for entry in pieces[1:]:
            t_switch, piece = entry[0], entry[1]
            width = entry[2] if len(entry) > 2 else self.width_s
            s = (t - t_switch) / width + 0.5
            live &= s > 0.0
            if not live.any():
                break
            at = _index(live)                    # the piece is evaluated where it counts
            t_at, s_at = t[at], s[at]
            new = [np.broadcast_to(v, t_at.shape) for v in piece(t_at, orders)]
            done, mid = _index(s_at >= 1.0), _index(s_at < 1.0)
            done_all, mid_all = _within(at, done), _within(at, mid)
            for v, nv in zip(value, new):
                v[done_all] = nv[done]
            if s_at[mid].size:
                blended = _blend([v[mid_all] for v in value], [nv[mid] for nv in new],
                                 _scaled_smootherstep(s_at[mid], width, orders))
                for v, b in zip(value, blended):
                    v[mid_all] = b
        return value

    def derivative_columns(self, t: np.ndarray, orders: int) -> list[list]:
        # _axis_array's columns are arrays of their own: the start blend writes into them
        cols = [self._axis_array(p, t, orders) for p in self.axes]
        if self.start is not None:      # the blend computed at the early times only
            early = _index(t < self.start_blend_s)
            sig = _scaled_smootherstep(t[early] / self.start_blend_s, self.start_blend_s, orders)
            for i in range(4):
                blended = _blend([float(self.start[i])] + [0.0] * MAX_ORDER,
                                 [v[early] for v in cols[i]], sig)
                for v, b in zip(cols[i], blended):
                    v[early] = b
        return cols

    def derivatives(self, t: float, orders: int = MAX_ORDER + 1) -> np.ndarray:
        if isinstance(t, np.ndarray):
            return np.array(self.derivative_columns(t, orders)).transpose(1, 0, 2)
        cols = [self._axis(p, t, orders) for p in self.axes]
        if self.start is not None and t < self.start_blend_s:
            sig = _scaled_smootherstep(t / self.start_blend_s, self.start_blend_s, orders)
            cols = [_blend([float(self.start[i])] + [0.0] * MAX_ORDER, cols[i], sig)
                    for i in range(4)]
        return np.array(cols).T


def smooth_slalom(start: np.ndarray | None, width_s: float = 2.0,
                  start_blend_s: float = 4.0) -> BlendedTrajectory:
    """The slalom (95) made C⁴: each breakpoint blended over ``width_s``.

    If ``start`` = [x y z ψ] of the vehicle is given, the reference begins there at rest and
    joins (95) by ``start_blend_s``.
    """
    x_pieces = [(None, PaperSlalom.X_PIECES[0][1])] + [
        (PaperSlalom.X_PIECES[i - 1][0], PaperSlalom.X_PIECES[i][1]) for i in range(1, 4)]
    y_pieces = [(None, PaperSlalom.Y_PIECES[0][1])] + [
        (PaperSlalom.Y_PIECES[i - 1][0], PaperSlalom.Y_PIECES[i][1]) for i in range(1, 3)]
    zero = [(None, constant_piece(0.0))]
    return BlendedTrajectory([x_pieces, y_pieces, zero, zero], width_s, start, start_blend_s)


class Hover(Trajectory):
    """Hold ``point`` (NED, m) at heading ``yaw`` (rad); optionally blended from ``start`` =
    [x y z ψ]."""

    def __init__(self, point=(0.0, 0.0, 0.0), yaw: float = 0.0, start: np.ndarray | None = None,
                 start_blend_s: float = 4.0):
        axes = [[(None, constant_piece(float(v)))] for v in (*point, yaw)]
        self._inner = BlendedTrajectory(axes, 1.0, start, start_blend_s)

    vectorised = True

    def derivative_columns(self, t: np.ndarray, orders: int) -> list[list]:
        return self._inner.derivative_columns(t, orders)

    def derivatives(self, t: float, orders: int = MAX_ORDER + 1) -> np.ndarray:
        return self._inner.derivatives(t, orders)


# ---------------------------------------------------------------------------
# More standard manoeuvres (NED, m, rad). Each is C⁴; given ``start`` = [x y z ψ]
# of the vehicle, it begins there at rest and joins the manoeuvre by start_blend_s.

def circle(center=(0.0, 0.0, 0.0), radius_m: float = 5.0, period_s: float = 20.0,
           start=None, start_blend_s: float = 4.0) -> BlendedTrajectory:
    """x = cx + R cos(ωt), y = cy + R sin(ωt), z = cz, ψ = 0."""
    w = 2 * math.pi / period_s
    x = sum_piece(constant_piece(center[0]), sine_piece(radius_m, w, -math.pi / (2 * w)))
    y = sum_piece(constant_piece(center[1]), sine_piece(radius_m, w, 0.0))
    axes = [[(None, x)], [(None, y)], [(None, constant_piece(center[2]))],
            [(None, constant_piece(0.0))]]
    return BlendedTrajectory(axes, 1.0, start, start_blend_s)


def figure_eight(center=(0.0, 0.0, 0.0), size_m: float = 6.0, period_s: float = 20.0,
                 start=None, start_blend_s: float = 4.0) -> BlendedTrajectory:
    """Lissajous 1:2: x = cx + A sin(ωt), y = cy + (A/2) sin(2ωt), z = cz, ψ = 0."""
    w = 2 * math.pi / period_s
    x = sum_piece(constant_piece(center[0]), sine_piece(size_m, w, 0.0))
    y = sum_piece(constant_piece(center[1]), sine_piece(size_m / 2, 2 * w, 0.0))
    axes = [[(None, x)], [(None, y)], [(None, constant_piece(center[2]))],
            [(None, constant_piece(0.0))]]
    return BlendedTrajectory(axes, 1.0, start, start_blend_s)


def waypoints(points, start=None, start_blend_s: float = 4.0) -> BlendedTrajectory:
    """Waypoints [(t_i, x, y, z, ψ), ...] in time order: hold each, move C⁴ to the next so as
    to arrive at t_i.

    The move to waypoint i is a smootherstep over [t_{i-1}, t_i] (the first one from t = 0).
    A step is two waypoints.
    """
    pts = [tuple(float(v) for v in p) for p in points]
    if not pts:
        raise ValueError("waypoints: need at least one point")
    if any(len(p) != 5 for p in pts):
        raise ValueError("waypoints: each point is [t, x, y, z, yaw]")
    times = [p[0] for p in pts]
    if any(b <= a for a, b in zip(times, times[1:])) or times[0] < 0:
        raise ValueError("waypoints: times must be >= 0 and strictly increasing")
    axes = []
    for axis in range(4):
        pieces = [(None, constant_piece(pts[0][axis + 1]))]
        for (t0, *_), (t1, *rest) in zip(pts, pts[1:]):
            pieces.append(((t0 + t1) / 2, constant_piece(rest[axis]), t1 - t0))
        axes.append(pieces)
    return BlendedTrajectory(axes, 1.0, start, start_blend_s)


def step(from_m=(0.0, 0.0, 0.0), to_m=(5.0, 0.0, 0.0), t_step_s: float = 5.0,
         duration_s: float = 3.0, start=None, start_blend_s: float = 4.0) -> BlendedTrajectory:
    """Hold ``from_m``, then a C⁴ step of ``duration_s`` to ``to_m`` that ends at
    t_step_s + duration_s."""
    return waypoints([(t_step_s, *from_m, 0.0), (t_step_s + duration_s, *to_m, 0.0)],
                     start, start_blend_s)


class Rejoin:
    """A controller that starts mid-run (a restart) rejoins the reference it is given smoothly.

    The reference handed to the controller is blended, over ``width_s`` from the
    first sample t0, from the vehicle's own motion at t0 (constant velocity from
    its position, heading held) into the received reference, with the C⁴
    smootherstep σ((t - t0)/width) and the Leibniz rule up to the order the
    sample carries (position, velocity, acceleration; yaw, rate, acceleration):
    the same construction as the corrected start at t = 0. Without it, a fresh
    controller meets metres of tracking error at once and its virtual controls
    (68)/(73) demand |R_1d| > 1 and commands of radians.
    """

    def __init__(self, t0: float, state: np.ndarray, width_s: float = 4.0):
        self.t0, self.width = float(t0), float(width_s)
        self.p0, self.v0 = np.array(state[0:3], dtype=float), np.array(state[3:6], dtype=float)
        self.yaw0 = float(state[8])

    def __call__(self, ref: ReferenceSample) -> ReferenceSample:
        dt = ref.t - self.t0
        if dt >= self.width:
            return ref
        sig = _scaled_smootherstep(max(0.0, dt) / self.width, self.width)
        own = [self.p0 + self.v0 * dt, self.v0, np.zeros(3)]
        theirs = [ref.pos, ref.vel, ref.acc]
        # yaw: the received yaw unwrapped next to the held heading, so the blend turns the short
        # way
        yaw_ref = self.yaw0 + math.remainder(ref.yaw - self.yaw0, 2.0 * math.pi)
        own_yaw, their_yaw = [self.yaw0, 0.0, 0.0], [yaw_ref, ref.yaw_rate, ref.yaw_acc]
        blend = lambda a, b: [  # noqa: E731
            a[n] + _sum(_BINOM[n][k] * sig[k] * (b[n - k] - a[n - k]) for k in range(n + 1))
            for n in range(3)]
        p, y = blend(own, theirs), blend(own_yaw, their_yaw)
        return ReferenceSample(ref.t, p[0], p[1], p[2], y[0], y[1], y[2])


#: Peaks of the smootherstep's derivatives on [0, 1]: max |σ'| = 2.4609, max |σ''| = 9.3720.
_SIGMA1_MAX, _SIGMA2_MAX = 2.4609375, 9.3720
#: A rejoin is planned to need at most this acceleration from the blend (m/s²): about 17° of
#: thrust tilt.
REJOIN_MAX_ACCEL_M_S2 = 3.0
REJOIN_MAX_WIDTH_S = 10.0


def rejoin_width_s(state: np.ndarray, ref: ReferenceSample, minimum_s: float,
                   max_accel_m_s2: float = REJOIN_MAX_ACCEL_M_S2) -> float:
    """Blend width T for :class:`Rejoin` from ``state`` into ``ref``.

    At least ``minimum_s``, and long enough that each of the blend's own terms at the start,
    σ'' gap / T² and 2 σ' |ė| / T (position gap, velocity gap ė), is within ``max_accel_m_s2``.
    The gap grows while the velocities differ, so the blend's peak can exceed that (up to 2.2x
    in tests/test_faults.py); it is a scale, not a limit. A fixed width fails a long outage:
    after 4.5 s on trim a vehicle coasting at the slalom's speed is 27 m off, and a 4 s rejoin
    pitches it past 85° (measured).
    """
    gap = float(np.linalg.norm(np.asarray(ref.pos) - state[0:3]))
    dv = float(np.linalg.norm(np.asarray(ref.vel) - state[3:6]))
    width = max(float(minimum_s), math.sqrt(_SIGMA2_MAX * gap / max_accel_m_s2),
                2.0 * _SIGMA1_MAX * dv / max_accel_m_s2)
    # The blend starts from the vehicle's own motion extrapolated at constant velocity: over a
    # long blend that runs away, so no longer than REJOIN_MAX_WIDTH_S.
    return min(width, max(float(minimum_s), REJOIN_MAX_WIDTH_S))


def reference_at(points: list[tuple[int, np.ndarray]], stamp: int) -> np.ndarray:
    """The reference at ``stamp`` from a horizon of points: exact if present, else a
    second-order Taylor step from the newest point at or before it (or the first)."""
    best = points[0]
    for p in points:
        if p[0] == stamp:
            return p[1]
        if p[0] <= stamp:
            best = p
    t0, a = best
    dt = (stamp - t0) * 1e-9
    out = a.copy()
    out[0:3] = a[0:3] + a[3:6] * dt + 0.5 * a[6:9] * dt * dt
    out[3:6] = a[3:6] + a[6:9] * dt
    out[9] = a[9] + a[10] * dt + 0.5 * a[11] * dt * dt
    out[10] = a[10] + a[11] * dt
    return out
