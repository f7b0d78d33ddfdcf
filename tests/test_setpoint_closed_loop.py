"""Setpoint plans flown by the DOBC in the offline loop (same objects as the nodes), 200 Hz,
disturbance on.

What the node-graph test (test_external_setpoints.py) asserts about command steps at a replanning
is grounded here: a planned switch (and a pre-emption mid-flight) leaves the command as smooth as
steady flight, while a goal given as a jump of the reference (what a naive setpoint handler does)
makes the command step by several times more.
"""

from __future__ import annotations

import bisect

import numpy as np

from heli_control.control.setpoint_planner import SetpointPlanner, Waypoint
from heli_control.control.trajectories import Hover, Trajectory
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate

RATE_HZ = 200.0


class Switched(Trajectory):
    """traj_i from t_i on: what the trajectory node's reference is after each replanning."""

    def __init__(self, pieces):
        self.times = [t for t, _ in pieces]
        self.pieces = [p for _, p in pieces]

    def derivatives(self, t):
        return self.pieces[max(0, bisect.bisect_right(self.times, t) - 1)].derivatives(t)


def _fly(traj, cfg):
    res = simulate(cfg, traj)
    assert res.end_reason == "completed"
    return res


def _steps_near(res, times, window=0.25):
    t = res.t[1:]
    steps = np.abs(np.diff(res.u, axis=0))
    near = np.zeros(len(t), bool)
    for a in times:
        near |= (t >= a) & (t <= a + window)
    return steps[near].max(axis=0), steps[~near & (t > 1.0)].max(axis=0)


def test_planned_switches_are_as_smooth_as_steady_flight_and_a_jump_is_not():
    cfg = RunConfig.from_files(scenario="external", duration_s=17.0, control_rate_hz=RATE_HZ)
    x0 = cfg.x0()
    hold = cfg.trajectory(x0)
    planner = SetpointPlanner(cfg.setpoint_limits, hold)
    first = planner.replan(2.0, [Waypoint((x0[0] + 2.0, x0[1] + 1.0, x0[2] - 1.0), 0.0)])
    # pre-empts mid-flight
    second = planner.replan(5.0, [Waypoint((x0[0] - 1.0, x0[1], x0[2]), 1.0)])
    planned = _fly(Switched([(0.0, hold), (2.0, first), (5.0, second)]), cfg)
    near, steady = _steps_near(planned, [2.0, 5.0])
    # within a tenth of the largest step of the rest of the flight (itself a manoeuvre's: the
    # implicit laws do not chatter)
    assert np.all(near <= 1.1 * steady), (near, steady)
    goal = np.array([x0[0] - 1.0, x0[1], x0[2]])
    # arrived (the plan ends before 16 s)
    assert np.linalg.norm(planned.x[-1, :3] - goal) < 0.1
    assert second.t_end < 16.0
    # A goal given as a jump of the reference instead: 0.5 m north steps δ_lon by several times the
    # steady maximum, 5 cm down steps δ_col likewise. (Smaller jumps hide in the super-twisting
    # law's own step at 200 Hz: 1 cm does not show in the command, which is why the node-graph test
    # also bounds the reference's own steps.)
    for offset, channel, ratio in (((0.5, 0.0, 0.0), 1, 3.0), ((0.0, 0.0, 0.05), 0, 1.5)):
        jump = Hover(tuple(x0[0:3] + np.array(offset)), float(x0[8]))
        jumped = _fly(Switched([(0.0, hold), (2.0, jump)]), cfg.with_(duration_s=4.0))
        near_jump, steady_jump = _steps_near(jumped, [2.0])
        assert near_jump[channel] > ratio * steady_jump[channel], (offset, near_jump, steady_jump)
