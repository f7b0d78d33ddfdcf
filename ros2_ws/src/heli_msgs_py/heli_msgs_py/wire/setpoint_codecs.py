"""External setpoints (command/pose, command/path, command/trajectory) → goals in the core's NED.

A setpoint arrives in ``odom`` (ENU, REP 103/105) as a geometry_msgs/PoseStamped, a nav_msgs/Path
or a trajectory_msgs/MultiDOFJointTrajectory; the frame conventions are those of
:mod:`heli_msgs_py.wire.frames`. Decoders validate what they read (frame, finite values, unit
quaternions, bounded coordinates, rates and times, point counts) and raise
:class:`~heli_msgs_py.wire.codecs.MessageError` with the reason, so the trajectory node can refuse
a setpoint without an exception escaping its callback.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from trajectory_msgs.msg import MultiDOFJointTrajectory

from heli_msgs_py.wire import frames
from heli_msgs_py.wire.codecs import MessageError, _finite, _vec3, ns_from_stamp
from heli_msgs_py.wire.topics import WORLD_FRAME

#: A setpoint's quaternion may be off unit norm by this much (hand-typed values such as 0.7071).
SETPOINT_QUATERNION_TOLERANCE = 1e-3
#: Coordinates beyond this (m) are refused: no plan goes to the other side of the planet.
SETPOINT_MAX_ABS_M = 1e4
#: At most this many poses/points in one setpoint.
SETPOINT_MAX_POINTS = 10000
#: Velocities (m/s, rad/s) and accelerations (m/s², rad/s²) of trajectory points beyond this
#: are refused.
SETPOINT_MAX_RATE = 1e3
#: time_from_start beyond this (s) is refused.
SETPOINT_MAX_TIME_S = 1e6


class SetpointPoint(NamedTuple):
    """One goal of a setpoint, in the core's NED frame (m, rad, s); the fields of the planner's
    Waypoint.

    ``time_s``: arrival time relative to the setpoint's start (timed trajectories only, else None).
    """

    pos: tuple[float, float, float]
    yaw: float | None = None
    time_s: float | None = None
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acc: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rate: float = 0.0
    yaw_acc: float = 0.0


def _check_frame(what: str, frame_id: str, world_frame: str) -> None:
    if frame_id.lstrip("/") != world_frame.lstrip("/"):
        raise MessageError(f"{what} frame_id '{frame_id}' is unknown: setpoints are accepted in "
                           f"'{world_frame}' (ENU, REP 103/105) only")


def _setpoint_position(what: str, p) -> tuple[float, float, float]:
    enu = _finite(f"{what} position", _vec3(p))
    if np.max(np.abs(enu)) > SETPOINT_MAX_ABS_M:
        raise MessageError(f"{what} position {enu.tolist()} is beyond {SETPOINT_MAX_ABS_M:g} m")
    return tuple(float(v) for v in frames.enu_to_ned(enu))


def _setpoint_yaw(what: str, o) -> float:
    q = _finite(f"{what} orientation", [o.x, o.y, o.z, o.w])
    n = math.hypot(*q)  # no overflow for huge components
    if not abs(n - 1.0) <= SETPOINT_QUATERNION_TOLERANCE:
        raise MessageError(f"{what} orientation is not a unit quaternion (norm {n:.6g})")
    return frames.yaw_enu_to_ned(frames.quaternion_yaw(q / n))


def _bounded(what: str, a: np.ndarray) -> None:
    if np.max(np.abs(a)) > SETPOINT_MAX_RATE:
        raise MessageError(f"{what} {a.tolist()} is beyond {SETPOINT_MAX_RATE:g}")


def _count(what: str, n: int) -> None:
    if n == 0:
        raise MessageError(f"{what} is empty")
    if n > SETPOINT_MAX_POINTS:
        raise MessageError(f"{what} has {n} points, more than {SETPOINT_MAX_POINTS}")


def decode_pose_setpoint(msg: PoseStamped,
                         world_frame: str = WORLD_FRAME) -> tuple[int, SetpointPoint]:
    """geometry_msgs/PoseStamped in ``odom`` (ENU) → (stamp ns, goal NED). Only the heading of the
    orientation is used (the vehicle's roll and pitch follow from the flight)."""
    _check_frame("pose setpoint", msg.header.frame_id, world_frame)
    pos = _setpoint_position("pose setpoint", msg.pose.position)
    yaw = _setpoint_yaw("pose setpoint", msg.pose.orientation)
    return ns_from_stamp(msg.header.stamp), SetpointPoint(pos, yaw)


def decode_path_setpoint(msg: Path,
                         world_frame: str = WORLD_FRAME) -> tuple[int, list[SetpointPoint]]:
    """nav_msgs/Path in ``odom`` → (stamp ns, goals NED in order). A pose's own frame_id must be
    empty or the path's."""
    _check_frame("path setpoint", msg.header.frame_id, world_frame)
    _count("path setpoint", len(msg.poses))
    out = []
    for i, ps in enumerate(msg.poses):
        what = f"path setpoint pose {i}"
        if ps.header.frame_id:
            _check_frame(what, ps.header.frame_id, world_frame)
        out.append(SetpointPoint(_setpoint_position(what, ps.pose.position),
                                 _setpoint_yaw(what, ps.pose.orientation)))
    return ns_from_stamp(msg.header.stamp), out


def decode_trajectory_setpoint(msg: MultiDOFJointTrajectory,
                               world_frame: str = WORLD_FRAME) -> tuple[int, list[SetpointPoint]]:
    """trajectory_msgs/MultiDOFJointTrajectory command (one joint) in ``odom`` → (stamp ns, timed
    goals NED).

    Each point: one transform (position, heading), optionally one velocity and one acceleration
    (world frame ENU linear, yaw rate/acceleration about ENU z, as in
    :func:`heli_msgs_py.wire.codecs.encode_reference`); time_from_start >= 0 and strictly
    increasing."""
    _check_frame("trajectory setpoint", msg.header.frame_id, world_frame)
    if len(msg.joint_names) != 1:
        raise MessageError("trajectory setpoint must have exactly one joint, "
                           f"got {list(msg.joint_names)}")
    _count("trajectory setpoint", len(msg.points))
    out, last = [], -math.inf
    for i, pt in enumerate(msg.points):
        what = f"trajectory setpoint point {i}"
        if len(pt.transforms) != 1:
            raise MessageError(f"{what} must have one transform, got {len(pt.transforms)}")
        if len(pt.velocities) > 1 or len(pt.accelerations) > 1:
            raise MessageError(f"{what} must have at most one velocity and one acceleration")
        t = pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9
        if pt.time_from_start.sec < 0 or pt.time_from_start.nanosec >= 1_000_000_000:
            raise MessageError(f"{what} time_from_start {pt.time_from_start.sec} s "
                               f"{pt.time_from_start.nanosec} ns is negative or malformed")
        if t > SETPOINT_MAX_TIME_S:
            raise MessageError(f"{what} time_from_start {t:g} s is beyond "
                               f"{SETPOINT_MAX_TIME_S:g} s")
        if not t > last:
            raise MessageError(f"{what} time_from_start {t:g} s is not after the previous point's")
        last = t
        tf = pt.transforms[0]
        vel = acc = (0.0, 0.0, 0.0)
        yaw_rate = yaw_acc = 0.0
        if pt.velocities:
            tw = pt.velocities[0]
            v = _finite(f"{what} velocity", [*_vec3(tw.linear), tw.angular.z])
            _bounded(f"{what} velocity", v)
            vel, yaw_rate = tuple(float(c) for c in frames.enu_to_ned(v[:3])), -float(v[3])
        if pt.accelerations:
            ac = pt.accelerations[0]
            a = _finite(f"{what} acceleration", [*_vec3(ac.linear), ac.angular.z])
            _bounded(f"{what} acceleration", a)
            acc, yaw_acc = tuple(float(c) for c in frames.enu_to_ned(a[:3])), -float(a[3])
        out.append(SetpointPoint(_setpoint_position(what, tf.translation),
                                 _setpoint_yaw(what, tf.rotation), t,
                                 vel, acc, yaw_rate, yaw_acc))
    return ns_from_stamp(msg.header.stamp), out
