"""Decoding external setpoints (heli_msgs_py.wire.codecs): ENU ``odom`` → core NED, and refusal
of bad messages.

Expected values are written independently in NED: east/north/up (x_E, y_N, z_U) is
(y, x, -z) in NED, and an ENU heading ψ_E is π/2 - ψ_E in NED.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped, Transform, Twist
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Path
import numpy as np
import pytest
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from heli_msgs_py.wire import setpoint_codecs as codecs
from heli_msgs_py.wire.codecs import MessageError


def _pose(x, y, z, yaw_enu=0.0, frame="odom", q=None) -> PoseStamped:
    m = PoseStamped()
    m.header.frame_id = frame
    m.header.stamp.sec = 3
    m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
    q = q if q is not None else (0.0, 0.0, math.sin(yaw_enu / 2), math.cos(yaw_enu / 2))
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = q
    return m


def _traj_point(t, pos, yaw_enu=0.0, vel=None, acc=None) -> MultiDOFJointTrajectoryPoint:
    pt = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x, tf.translation.y, tf.translation.z = pos
    tf.rotation.z, tf.rotation.w = math.sin(yaw_enu / 2), math.cos(yaw_enu / 2)
    pt.transforms = [tf]
    if vel is not None:
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z = vel
        pt.velocities = [tw]
    if acc is not None:
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z = acc
        pt.accelerations = [tw]
    pt.time_from_start.sec, pt.time_from_start.nanosec = int(t), int(round((t - int(t)) * 1e9))
    return pt


def test_pose_enu_to_ned():
    stamp, p = codecs.decode_pose_setpoint(_pose(1.0, 2.0, 3.0, yaw_enu=math.pi / 2))
    assert stamp == 3_000_000_000
    assert p.pos == (2.0, 1.0, -3.0)
    assert p.yaw == pytest.approx(0.0)        # facing north in ENU = ψ 0 in NED
    _, p = codecs.decode_pose_setpoint(_pose(0, 0, 0, yaw_enu=0.0, frame="/odom"))
    assert p.yaw == pytest.approx(math.pi / 2)  # facing east
    # within 1e-3 of unit
    _, p = codecs.decode_pose_setpoint(_pose(0, 0, 0, q=(0.0, 0.0, 0.0, 0.9995)))
    assert p.yaw == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("msg, reason", [
    (_pose(1, 2, 3, frame="map"), "frame_id 'map' is unknown"),
    (_pose(1, 2, 3, frame=""), "frame_id '' is unknown"),
    (_pose(float("nan"), 2, 3), "position has a non-finite value"),
    (_pose(1, float("inf"), 3), "position has a non-finite value"),
    (_pose(1, 2, 3, q=(0.0, 0.0, 0.0, 0.0)), "not a unit quaternion"),
    (_pose(1, 2, 3, q=(0.0, 0.0, 0.5, 0.5)), "not a unit quaternion"),
    (_pose(1, 2, 3, q=(0.0, 0.0, float("nan"), 1.0)), "orientation has a non-finite value"),
    (_pose(2e4, 0, 0), "beyond 10000 m"),
])
def test_bad_pose_refused_with_reason(msg, reason):
    with pytest.raises(MessageError, match=reason):
        codecs.decode_pose_setpoint(msg)


def test_path_in_order_and_refusals():
    path = Path()
    path.header.frame_id = "odom"
    path.poses = [_pose(1, 0, 2), _pose(0, 1, 2, frame=""), _pose(3, 3, 1, yaw_enu=math.pi)]
    _, pts = codecs.decode_path_setpoint(path)
    assert [p.pos for p in pts] == [(0.0, 1.0, -2.0), (1.0, 0.0, -2.0), (3.0, 3.0, -1.0)]
    assert pts[2].yaw == pytest.approx(-math.pi / 2)  # facing west
    assert all(p.time_s is None for p in pts)
    with pytest.raises(MessageError, match="path setpoint is empty"):
        codecs.decode_path_setpoint(Path(header=path.header))
    path.poses[1].header.frame_id = "base_link"
    with pytest.raises(MessageError, match="pose 1 frame_id 'base_link' is unknown"):
        codecs.decode_path_setpoint(path)


def test_trajectory_points_times_and_rates():
    m = MultiDOFJointTrajectory()
    m.header.frame_id = "odom"
    m.joint_names = ["base_link"]
    m.points = [_traj_point(1.5, (1, 2, 3), vel=(0.1, 0.2, 0.3, 0.4), acc=(0.0, 0.0, 1.0, -0.5)),
                _traj_point(4.0, (2, 2, 3))]
    _, pts = codecs.decode_trajectory_setpoint(m)
    assert pts[0].time_s == pytest.approx(1.5) and pts[1].time_s == pytest.approx(4.0)
    assert pts[0].vel == (0.2, 0.1, -0.3) and pts[0].yaw_rate == -0.4
    assert pts[0].acc == (0.0, 0.0, -1.0) and pts[0].yaw_acc == 0.5
    assert pts[1].vel == (0.0, 0.0, 0.0)
    m.points[1].time_from_start.sec = 1
    with pytest.raises(MessageError, match="point 1 time_from_start 1.* is not after"):
        codecs.decode_trajectory_setpoint(m)
    m.points = []
    with pytest.raises(MessageError, match="empty"):
        codecs.decode_trajectory_setpoint(m)
    m.points = [_traj_point(1.0, (0, 0, 0))]
    m.joint_names = []
    with pytest.raises(MessageError, match="exactly one joint"):
        codecs.decode_trajectory_setpoint(m)


floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-50, 50))
frames_ = st.sampled_from(["odom", "/odom", "map", "", "base_link", "world"])


@st.composite
def pose_messages(draw):
    q = [draw(floats) for _ in range(4)]
    if draw(st.booleans()):
        n = math.sqrt(sum(c * c for c in q)) if all(math.isfinite(c) for c in q) else 0.0
        q = [c / n for c in q] if n > 1e-9 and math.isfinite(n) else q
    return _pose(draw(floats), draw(floats), draw(floats), frame=draw(frames_), q=tuple(q))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pose_messages())
def test_malformed_pose_only_ever_raises_message_error(msg):
    try:
        _, p = codecs.decode_pose_setpoint(msg)
    except MessageError:
        return
    assert all(math.isfinite(v) for v in (*p.pos, p.yaw))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(pose_messages(), max_size=4), frames_)
def test_malformed_path_only_ever_raises_message_error(poses, frame):
    path = Path()
    path.header.frame_id = frame
    path.poses = poses
    try:
        _, pts = codecs.decode_path_setpoint(path)
    except MessageError:
        return
    assert pts and all(math.isfinite(v) for p in pts for v in (*p.pos, p.yaw))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(0, 100), st.tuples(floats, floats, floats), st.booleans(),
                          st.tuples(floats, floats, floats, floats)), max_size=4),
       frames_, st.integers(0, 2), st.integers(-3, 3), st.integers(0, 2 ** 32 - 1))
def test_malformed_trajectory_only_ever_raises_message_error(points, frame, n_joints, sec,
                                                             nanosec):
    m = MultiDOFJointTrajectory()
    m.header.frame_id = frame
    m.joint_names = ["j"] * n_joints
    for t, pos, with_rates, rates in points:
        m.points.append(_traj_point(t, pos, vel=rates if with_rates else None,
                                    acc=rates if with_rates else None))
    if m.points:
        m.points[0].time_from_start.sec, m.points[0].time_from_start.nanosec = sec, nanosec
    try:
        _, pts = codecs.decode_trajectory_setpoint(m)
    except MessageError:
        return
    flat = [v for p in pts
            for v in (*p.pos, p.yaw, p.time_s, *p.vel, *p.acc, p.yaw_rate, p.yaw_acc)]
    assert pts and np.all(np.isfinite(flat))
    assert all(b.time_s > a.time_s for a, b in zip(pts, pts[1:])) and pts[0].time_s >= 0
