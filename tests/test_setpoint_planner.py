"""The external-setpoint planner (heli_control.control.setpoint_planner), against independent
computations.

Continuity is checked against the previous plan's own derivatives and, numerically,
by finite differences across t0; limits by dense sampling (4x the planner's own
check) with the tilt from the thrust relation atan2(|a_xy|, g - a_z).
"""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.polynomial import polynomial as P
import pytest

from heli_control.control.setpoint_planner import (
    N_CHECK,
    SetpointLimits,
    SetpointPlanner,
    Waypoint,
    plan,
    wrap_angle,
)
from heli_control.control.trajectories import Hover, smooth_slalom
from heli_control.sim.config import RunConfig
from heli_msgs_py.params.param_file import ParameterError

LIM = SetpointLimits()
REST = Hover((1.0, -2.0, -3.0), 0.3)


def _dense(traj, t0: float, t1: float, n: int | None = None) -> np.ndarray:
    """``traj``'s derivatives (orders 0..2) at ``n`` instants from t0 to t1, by default four times
    as many as the planner's own limit check samples (N_CHECK per segment), evaluated from the
    segments' coefficients with numpy.polynomial rather than the planner's own Horner sums."""
    if n is None:
        n = 4 * N_CHECK * len(traj.segments)
    ts = np.linspace(t0, t1, n)
    starts = np.array([seg.t_start for seg in traj.segments])
    index = np.clip(np.searchsorted(starts, ts, side="right") - 1, 0, len(starts) - 1)
    out = np.empty((n, 3, 4))
    for i, seg in enumerate(traj.segments):
        mine = index == i
        s = np.clip((ts[mine] - seg.t_start) / seg.duration, 0.0, 1.0)
        for k in range(3):  # d^k/dt^k = d^k/ds^k / duration^k; (4, m) -> (m, 4)
            out[mine, k] = P.polyval(s, P.polyder(seg.coeffs, k, axis=0)).T / seg.duration ** k
    return out


def _assert_within_limits(traj, t0: float, t1: float, lim: SetpointLimits = LIM) -> None:
    d = _dense(traj, t0, t1)
    vel, acc = d[:, 1, :3], d[:, 2, :3]
    assert np.max(np.linalg.norm(vel, axis=1)) <= lim.max_speed_m_s * (1 + 1e-9)
    assert np.max(np.abs(vel[:, 2])) <= lim.max_vertical_speed_m_s * (1 + 1e-9)
    assert np.max(np.linalg.norm(acc, axis=1)) <= lim.max_acceleration_m_s2 * (1 + 1e-9)
    tilt = np.arctan2(np.hypot(acc[:, 0], acc[:, 1]), 9.81 - acc[:, 2])
    assert np.max(tilt) <= lim.max_tilt_rad * (1 + 1e-9)
    assert np.max(np.abs(d[:, 1, 3])) <= lim.max_yaw_rate_rad_s * (1 + 1e-9)


def _assert_continuous_at(old, new, t0: float) -> None:
    """Every derivative (orders 0..4, all axes) equal at t0, and the finite-difference
    derivatives just after t0 (new) match those just before (old)."""
    np.testing.assert_allclose(new.derivatives(t0), old.derivatives(t0), atol=1e-9)
    h = 1e-6
    for k in range(4):  # d^(k+1) from differences of d^k, on either side of t0
        before = (old.derivatives(t0)[k] - old.derivatives(t0 - h)[k]) / h
        after = (new.derivatives(t0 + h)[k] - new.derivatives(t0)[k]) / h
        scale = 1 + np.max(np.abs(old.derivatives(t0)[k + 1]))
        assert np.max(np.abs(after - before)) < 1e-3 * scale, (k, before, after)


def test_pose_from_rest_reaches_goal_at_rest_within_limits():
    p = plan(2.0, REST.derivatives(2.0), [Waypoint((11.0, 3.0, -5.0), 2.0)], LIM)
    assert p.within_limits and p.t_start == 2.0
    _assert_continuous_at(REST, p, 2.0)
    end = p.derivatives(p.t_end + 1.0)
    np.testing.assert_allclose(end[0], [11.0, 3.0, -5.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(end[1:], 0.0, atol=1e-12)
    _assert_within_limits(p, 2.0, p.t_end)
    # The duration is the rest-to-rest bound of the docstring: for 11.4 m the speed limit binds,
    # peak speed 315/128·D/T (the smootherstep's) = 98 % of 2 m/s; the path is a straight line.
    d = math.dist((1, -2, -3), (11, 3, -5))
    assert p.t_end - 2.0 == pytest.approx(315 / 128 * d / (0.98 * 2.0), rel=1e-9)
    speed = np.linalg.norm(_dense(p, 2.0, p.t_end, 20001)[:, 1, :3], axis=1)
    assert np.max(speed) == pytest.approx(0.98 * 2.0, rel=1e-6)


def test_preemption_is_continuous_and_within_limits_at_any_time():
    sp = SetpointPlanner(LIM, REST)
    first = sp.replan(0.0, [Waypoint((10.0, 5.0, -2.0), 1.0)])
    for t0 in np.linspace(0.5, first.t_end - 0.5, 9):
        sp.current = first
        for goal in ((-5.0, 0.0, 0.0), (20.0, 5.0, -2.0), (10.0, -5.0, -6.0)):
            new = sp.replan(float(t0), [Waypoint(goal, -3.0)])
            sp.current = first
            _assert_continuous_at(first, new, float(t0))
            assert new.within_limits
            _assert_within_limits(new, float(t0), new.t_end)
            np.testing.assert_allclose(new.derivatives(new.t_end)[0, :3], goal, atol=1e-9)


def test_waypoint_list_visits_each_point_at_rest_in_order():
    pts = [(2.0, 0.0, -3.0), (2.0, 4.0, -3.0), (0.0, 4.0, -1.0)]
    p = plan(0.0, REST.derivatives(0.0), [Waypoint(q, None) for q in pts], LIM)
    assert len(p.arrival_times) == 3 and p.arrival_times == sorted(p.arrival_times)
    for t, q in zip(p.arrival_times, pts):
        d = p.derivatives(t)
        np.testing.assert_allclose(d[0, :3], q, atol=1e-9)
        np.testing.assert_allclose(d[1:], 0.0, atol=1e-9)
        assert d[0, 3] == pytest.approx(0.3)  # yaw None keeps the heading
    _assert_within_limits(p, 0.0, p.t_end)


def test_timed_waypoints_arrive_on_time_or_later_when_limits_need_it():
    wps = [Waypoint((1.0, -1.0, -3.0), 0.3, time_s=10.0),
           Waypoint((1.0, -1.3, -3.0), 0.3, time_s=12.0),
           Waypoint((40.0, -1.3, -3.0), 0.3, time_s=13.0)]
    p = plan(5.0, REST.derivatives(5.0), wps, LIM, time_origin=5.0)
    assert p.arrival_times[0] == pytest.approx(15.0)    # feasible: on time
    assert p.arrival_times[1] == pytest.approx(17.0)
    assert p.arrival_times[2] > 18.0 + 10.0             # 38.5 m in 1 s is not: later, in limits
    _assert_within_limits(p, 5.0, p.t_end)


def test_yaw_turns_the_short_way_across_pi():
    start = Hover((0.0, 0.0, 0.0), math.radians(170))
    p = plan(0.0, start.derivatives(0.0), [Waypoint((0.0, 0.0, 0.0), math.radians(-170))], LIM)
    yaw = _dense(p, 0.0, p.t_end)[:, 0, 3]
    assert np.all(np.diff(yaw) >= -1e-12)                # monotone, through +180
    assert yaw[-1] == pytest.approx(math.radians(190))   # = -170 deg, 20 deg away, not 340
    assert wrap_angle(yaw[-1]) == pytest.approx(math.radians(-170))


def test_preempting_a_fast_scenario_says_it_exceeds_the_limits_but_stays_continuous():
    slalom = smooth_slalom(np.array([8.0, 2.0, 1.0, 0.2]))
    p = plan(8.0, slalom.derivatives(8.0), [Waypoint((0.0, 0.0, 0.0), 0.0)], LIM)
    _assert_continuous_at(slalom, p, 8.0)
    assert not p.within_limits                           # it starts at 12 m/s, 6x the limit
    np.testing.assert_allclose(p.derivatives(p.t_end)[0], [0.0, 0.0, 0.0, 0.0], atol=1e-9)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(-30, 30), min_size=3, max_size=3), st.floats(-math.pi, math.pi),
       st.floats(0.05, 0.95))
def test_random_goals_and_preemption_times_keep_limits(goal, yaw, frac):
    sp = SetpointPlanner(LIM, REST)
    first = sp.replan(0.0, [Waypoint((5.0, 5.0, -5.0), 1.0)])
    t0 = frac * first.t_end
    new = sp.replan(t0, [Waypoint(tuple(goal), yaw)])
    np.testing.assert_allclose(new.derivatives(t0), first.derivatives(t0), atol=1e-9)
    assert new.within_limits
    _assert_within_limits(new, t0, new.t_end)


def test_limits_from_parameter_files(tmp_path):
    cfg = RunConfig.from_files()
    assert cfg.setpoint_limits == SetpointLimits(2.0, 1.0, 1.0, 0.35, 0.5, 1.0)
    f = tmp_path / "bad.yaml"
    f.write_text("/**:\n  ros__parameters:\n    setpoints:\n      max_speed_m_s: -1.0\n")
    with pytest.raises(ParameterError, match="setpoints.max_speed_m_s.*0.001 to 100"):
        RunConfig.from_files([*_defaults(), f])
    f.write_text("/**:\n  ros__parameters:\n    setpoints:\n      max_sped: 1.0\n")
    with pytest.raises(ParameterError, match="max_sped"):
        RunConfig.from_files([*_defaults(), f])
    with pytest.raises(ParameterError, match="max_tilt_rad.*0.001 to 1.57"):
        SetpointLimits(max_tilt_rad=1.6)


def _defaults():
    from heli_control.sim.config import default_parameter_files
    return default_parameter_files()
