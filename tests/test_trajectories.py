"""Reference trajectories: eq. (95) as printed, its C⁴ smoothing, hover, and the sample
container."""

import math

import numpy as np
import pytest

from heli_control.control.trajectories import (
    MAX_ORDER,
    Hover,
    PaperSlalom,
    ReferenceSample,
    smooth_slalom,
    smootherstep,
    waypoints,
)

START = np.array([8.0, 2.0, 1.0, 0.2])  # P0 and ψ0 of Section 5
WIDTH, START_BLEND = 2.0, 4.0
X_BREAKS = (6.0, 11.0, 17.0)
Y_BREAKS = (3.0, 13.0)


def eq95(t):
    """x_d, y_d of (95), typed from the paper."""
    if t <= 6:
        x = t ** 2
    elif t <= 11:
        x = 12 * t - 36
    elif t <= 17:
        x = -t ** 2 + 34 * t - 157
    else:
        x = 132.0
    y = 5 * math.sin(math.pi / 5 * (t - 3)) if 3 < t <= 13 else 0.0
    return x, y


def eq95_first_derivative(t):
    if t <= 6:
        dx = 2 * t
    elif t <= 11:
        dx = 12.0
    elif t <= 17:
        dx = -2 * t + 34
    else:
        dx = 0.0
    dy = math.pi * math.cos(math.pi / 5 * (t - 3)) if 3 < t <= 13 else 0.0
    return dx, dy


# ---------------------------------------------------------------------------
# (95) as printed

@pytest.mark.parametrize("t", [0.0, 1.5, 3.0, 4.2, 6.0, 7.7, 11.0, 12.5, 13.0, 15.1, 17.0, 20.0,
                               25.0])
def test_paper_slalom_matches_eq95(t):
    d = PaperSlalom().derivatives(t)
    x, y = eq95(t)
    dx, dy = eq95_first_derivative(t)
    assert d[0, 0] == pytest.approx(x, abs=1e-12)
    assert d[0, 1] == pytest.approx(y, abs=1e-12)
    assert d[1, 0] == pytest.approx(dx, abs=1e-12)
    assert d[1, 1] == pytest.approx(dy, abs=1e-12)
    assert np.all(d[:, 2:] == 0.0)  # z_d = 0, ψ_d = 0
    s = PaperSlalom().sample(t)
    np.testing.assert_allclose(s.pos, [x, y, 0], atol=1e-12)
    assert s.yaw == 0.0


def test_paper_slalom_derivatives_agree_with_finite_differences():
    tr = PaperSlalom()
    rng = np.random.default_rng(1)
    eps = 1e-6
    for t in rng.uniform(0.1, 24.9, 200):
        if min(abs(t - b) for b in X_BREAKS + Y_BREAKS) < 1e-4:
            continue
        fd = (tr.derivatives(t + eps) - tr.derivatives(t - eps)) / (2 * eps)
        np.testing.assert_allclose(fd[:MAX_ORDER], tr.derivatives(t)[1:], atol=1e-5)


def _jump(tr, t, eta=1e-9):
    return tr.derivatives(t + eta) - tr.derivatives(t - eta)


@pytest.mark.parametrize("b,dd_jump", [(6.0, -2.0), (11.0, -2.0), (17.0, 2.0)])
def test_eq95_x_is_c1_with_acceleration_jumps(b, dd_jump):
    j = _jump(PaperSlalom(), b)[:, 0]
    assert abs(j[0]) < 1e-6
    assert abs(j[1]) < 1e-6
    assert j[2] == pytest.approx(dd_jump, abs=1e-9)


@pytest.mark.parametrize("b,sign", [(3.0, 1.0), (13.0, -1.0)])
def test_eq95_y_is_only_c0(b, sign):
    """Finding: y_d of (95) has a slope jump of π m/s at 3 s and 13 s (Assumption 4 asks C⁴)."""
    j = _jump(PaperSlalom(), b)[:, 1]
    assert abs(j[0]) < 1e-6
    assert j[1] == pytest.approx(sign * math.pi, abs=1e-6)


def test_eq95_starts_away_from_initial_position():
    p = PaperSlalom().sample(0.0).pos
    assert np.linalg.norm(START[:3] - p) == pytest.approx(math.sqrt(69.0))  # 8.3 m


# ---------------------------------------------------------------------------
# smooth_slalom: C⁴

def _edges():
    edges = {START_BLEND}
    for b in X_BREAKS + Y_BREAKS:
        edges |= {b - WIDTH / 2, b, b + WIDTH / 2}
    return sorted(edges)


@pytest.fixture(scope="module")
def smooth():
    return smooth_slalom(START, WIDTH, START_BLEND)


@pytest.mark.parametrize("edge", _edges())
def test_smooth_slalom_c4_at_every_blend_edge_and_breakpoint(smooth, edge):
    eta = 1e-8
    left, right = smooth.derivatives(edge - eta), smooth.derivatives(edge + eta)
    # The 5th derivative is bounded (|σ⁽⁵⁾| <= 15120 over width⁵ = 32, times the
    # piece mismatch), so across 2η every order 0..4 moves by < 1e-4.
    np.testing.assert_allclose(left, right, rtol=0, atol=1e-4)


def test_smooth_slalom_analytic_derivatives_match_finite_differences(smooth):
    rng = np.random.default_rng(2024)
    eps = 1e-5
    for t in rng.uniform(0.0 + eps, 25.0, 300):
        d = smooth.derivatives(t)
        fd = (smooth.derivatives(t + eps) - smooth.derivatives(t - eps)) / (2 * eps)
        scale = 1.0 + np.abs(d[1:])
        assert np.all(np.abs(fd[:MAX_ORDER] - d[1:]) < 1e-4 * scale), f"t={t}"


def test_smooth_slalom_starts_at_start_state_at_rest(smooth):
    d = smooth.derivatives(0.0)
    np.testing.assert_array_equal(d[0], START)
    np.testing.assert_array_equal(d[1:], 0.0)
    s = smooth.sample(0.0)
    np.testing.assert_array_equal(s.pos, START[:3])
    assert s.yaw == START[3]


@pytest.mark.parametrize("t", [8.5, 15.0, 20.0, 24.0])
def test_smooth_slalom_equals_eq95_away_from_blends(smooth, t):
    d = smooth.derivatives(t)
    paper = PaperSlalom().derivatives(t)
    np.testing.assert_allclose(d, paper, atol=1e-12)
    x, y = eq95(t)
    assert d[0, 0] == pytest.approx(x) and d[0, 1] == pytest.approx(y)


def test_smooth_slalom_stays_near_eq95_inside_blends(smooth):
    # Blending two pieces that agree in value (x) stays within the gap between
    # them; for y, the pieces are ~π·1 s apart at most.
    for t in np.linspace(5.0, 18.0, 131):
        d = smooth.derivatives(t)
        x, y = eq95(t)
        assert abs(d[0, 0] - x) < 1.0
        assert abs(d[0, 1] - y) < math.pi


def test_smooth_slalom_bounded_acceleration(smooth):
    """The smoothed path needs moderate acceleration (|P̈| <= a few m/s²), unlike a C⁰ jump."""
    acc = np.array([smooth.derivatives(t)[2, :3] for t in np.linspace(0, 25, 2501)])
    assert np.max(np.linalg.norm(acc, axis=1)) < 10.0


def test_smootherstep_properties():
    assert smootherstep(0.0) == [0.0] * 5
    assert smootherstep(1.0) == [1.0, 0.0, 0.0, 0.0, 0.0]
    assert smootherstep(0.5)[0] == pytest.approx(0.5)
    # Monotone on [0, 1]; its first four derivatives vanish at both ends.
    s = np.linspace(0, 1, 1001)
    vals = [smootherstep(v)[0] for v in s]
    assert np.all(np.diff(vals) >= 0)
    for end in (1e-9, 1 - 1e-9):
        np.testing.assert_allclose(smootherstep(end)[1:], 0.0, atol=1e-4)  # σ⁽⁵⁾(0) = 15120
    # σ(s) = 126 s⁵ - 420 s⁶ + 540 s⁷ - 315 s⁸ + 70 s⁹
    v = 0.3
    assert smootherstep(v)[0] == pytest.approx(
        126 * v ** 5 - 420 * v ** 6 + 540 * v ** 7 - 315 * v ** 8 + 70 * v ** 9)


def test_smooth_slalom_without_start_is_eq95_at_zero():
    tr = smooth_slalom(None, WIDTH)
    np.testing.assert_allclose(tr.derivatives(0.0), PaperSlalom().derivatives(0.0), atol=1e-12)


# ---------------------------------------------------------------------------
# Hover and ReferenceSample

@pytest.mark.parametrize("t", [0.0, 1.0, 10.0, 100.0])
def test_hover_holds_the_point(t):
    tr = Hover((1.0, -2.0, -3.0), 0.4)
    d = tr.derivatives(t)
    np.testing.assert_array_equal(d[0], [1.0, -2.0, -3.0, 0.4])
    np.testing.assert_array_equal(d[1:], 0.0)


def test_hover_blended_from_start():
    tr = Hover((0.0, 0.0, 0.0), 0.0, START, 4.0)
    np.testing.assert_array_equal(tr.derivatives(0.0)[0], START)
    np.testing.assert_array_equal(tr.derivatives(0.0)[1:], 0.0)
    np.testing.assert_allclose(tr.derivatives(4.0)[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(tr.derivatives(2.0)[0], START / 2, atol=1e-12)  # σ(½) = ½
    # Moves monotonically from start to point.
    xs = [tr.derivatives(t)[0, 0] for t in np.linspace(0, 4, 81)]
    assert np.all(np.diff(xs) <= 0)


def test_reference_sample_round_trip():
    rng = np.random.default_rng(3)
    a = rng.normal(size=12)
    s = ReferenceSample.from_array(1.25, a)
    assert s.t == 1.25
    np.testing.assert_array_equal(s.as_array(), a)
    np.testing.assert_array_equal(s.pos, a[0:3])
    np.testing.assert_array_equal(s.vel, a[3:6])
    np.testing.assert_array_equal(s.acc, a[6:9])
    assert (s.yaw, s.yaw_rate, s.yaw_acc) == (a[9], a[10], a[11])
    # from_array copies: mutating the source does not change the sample.
    a[0] = 1e9
    assert s.pos[0] != 1e9


def test_sample_matches_derivatives(smooth):
    t = 9.3
    d = smooth.derivatives(t)
    s = smooth.sample(t)
    np.testing.assert_array_equal(s.as_array(),
                                  np.concatenate([d[0, :3], d[1, :3], d[2, :3], d[:3, 3]]))


def _all_references():
    from heli_control.sim.config import RunConfig
    base = RunConfig.from_files()
    out = []
    for scenario in ("slalom", "hover", "circle", "figure8", "step"):
        for variant in ("corrected", "paper"):
            cfg = base.with_(scenario=scenario, variant=variant)
            out += [(f"{scenario}-{variant}", cfg.trajectory()),
                    (f"{scenario}-{variant}-raw", cfg.paper_trajectory())]
    wp = waypoints([(2.0, 0.0, 0.0, -1.0, 0.0), (5.0, 3.0, 1.0, -2.0, 0.5),
                    (6.0, 3.0, 4.0, -2.0, -0.5)],
                   start=np.array([1.0, 1.0, 0.0, 0.2]))
    return out + [("waypoints", wp)]


@pytest.mark.parametrize("name,traj", _all_references(),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_sample_array_equals_sample_bit_for_bit(name, traj):
    # every 7th millisecond of 30 s (7 shares no factor with the pieces' and blends' lengths in
    # ms, so the samples fall at a different phase in each), every breakpoint of (95) and every
    # blend edge, and times around them
    edges = [0.0, 3.0, 4.0, 6.0, 11.0, 13.0, 17.0, 2.0, 5.0, 7.0, 10.0, 12.0, 14.0, 16.0, 18.0]
    ts = np.concatenate([np.arange(0, 30001, 7) * 1e-3, edges, np.nextafter(edges, 40.0),
                         np.nextafter(edges, -1.0)])
    ts = ts[ts >= 0.0]
    want = np.array([traj.sample(float(t)).as_array() for t in ts])
    # in this order each piece and blend holds at scattered entries; in time order (as a run
    # samples) at one run of entries each, which the array code takes as slices
    order = np.argsort(ts, kind="stable")
    for times, rows_want in ((ts, want), (ts[order], want[order])):
        rows = traj.sample_array(times)
        assert rows.shape == (len(times), 12)
        np.testing.assert_array_equal(rows, rows_want)
    assert traj.vectorised
