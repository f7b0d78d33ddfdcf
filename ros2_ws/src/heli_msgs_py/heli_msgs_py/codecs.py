"""numpy ↔ standard ROS messages. The frame conventions are those of :mod:`heli_msgs_py.frames`.

Decoders validate what they read and raise :class:`MessageError` with the
reason (non-finite value, wrong length, wrong names, wrong frame), so a node
can reject a message without an exception escaping its callback.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, Transform, Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from rosgraph_msgs.msg import Clock

from heli_msgs_py import frames
from heli_msgs_py.topics import BODY_FRAME, WORLD_FRAME

INPUT_NAMES = ("delta_col", "delta_lon", "delta_lat", "delta_ped")
JOINT_NAME = "heli_reference"


class MessageError(ValueError):
    """A message that cannot be used; the text says why."""


def stamp_from_ns(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def ns_from_stamp(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _finite(name: str, values) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(a)):
        raise MessageError(f"{name} has a non-finite value: {a.tolist()}")
    return a


def _vec3(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


def _set3(target, v) -> None:
    target.x, target.y, target.z = float(v[0]), float(v[1]), float(v[2])


# --- Odometry -----------------------------------------------------------------
def encode_odometry(x: np.ndarray, stamp_ns: int, world_frame: str = WORLD_FRAME,
                    body_frame: str = BODY_FRAME) -> Odometry:
    """Core state (NED/FRD) → nav_msgs/Odometry (pose in ``odom`` ENU, twist in ``base_link`` FLU)."""
    pos, q, vel, rates = frames.state_to_wire(x)
    msg = Odometry()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = world_frame
    msg.child_frame_id = body_frame
    _set3(msg.pose.pose.position, pos)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = (float(c) for c in q)
    _set3(msg.twist.twist.linear, vel)
    _set3(msg.twist.twist.angular, rates)
    return msg


def decode_odometry(msg: Odometry, world_frame: str = WORLD_FRAME) -> tuple[int, np.ndarray]:
    """nav_msgs/Odometry → (stamp ns, core state NED/FRD)."""
    if msg.header.frame_id.lstrip("/") != world_frame.lstrip("/"):
        raise MessageError(f"odometry frame_id '{msg.header.frame_id}' is not '{world_frame}'")
    pos = _finite("odometry position", _vec3(msg.pose.pose.position))
    o = msg.pose.pose.orientation
    q = _finite("odometry orientation", [o.x, o.y, o.z, o.w])
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > 1e-6:
        raise MessageError(f"odometry orientation is not a unit quaternion (norm {n:.6g})")
    vel = _finite("odometry linear velocity", _vec3(msg.twist.twist.linear))
    rates = _finite("odometry angular velocity", _vec3(msg.twist.twist.angular))
    return ns_from_stamp(msg.header.stamp), frames.wire_to_state(pos, q, vel, rates)


# --- Disturbance ------------------------------------------------------------
def encode_disturbance(d: np.ndarray, stamp_ns: int, frame: str = WORLD_FRAME) -> AccelStamped:
    """[d_V d_Ω] → AccelStamped: linear = d_V in ``odom`` (ENU), angular = d_Ω in ``base_link`` (FLU)."""
    lin, ang = frames.disturbance_to_wire(d)
    msg = AccelStamped()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame
    _set3(msg.accel.linear, lin)
    _set3(msg.accel.angular, ang)
    return msg


def decode_disturbance(msg: AccelStamped) -> tuple[int, np.ndarray]:
    lin = _finite("disturbance linear", _vec3(msg.accel.linear))
    ang = _finite("disturbance angular", _vec3(msg.accel.angular))
    return ns_from_stamp(msg.header.stamp), frames.wire_to_disturbance(lin, ang)


# --- Reference ----------------------------------------------------------------
def encode_reference(samples: list[tuple[int, np.ndarray]], stamp_ns: int,
                     frame: str = WORLD_FRAME) -> MultiDOFJointTrajectory:
    """[(t_ns, ReferenceSample array NED)] → MultiDOFJointTrajectory in ``odom`` (ENU).

    One point per sample, ``time_from_start`` relative to ``header.stamp``:
    transforms = position and heading, velocities/accelerations = world-frame
    linear parts and yaw rate/acceleration about ENU z (RotorS convention).
    """
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame
    msg.joint_names = [JOINT_NAME]
    for t_ns, ref in samples:
        pos, vel, acc, yaw, yaw_rate, yaw_acc = frames.reference_to_wire(ref)
        pt = MultiDOFJointTrajectoryPoint()
        tf, tw, ac = Transform(), Twist(), Twist()
        _set3(tf.translation, pos)
        q = frames.yaw_quaternion(yaw)
        tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = (float(c) for c in q)
        _set3(tw.linear, vel)
        tw.angular.z = float(yaw_rate)
        _set3(ac.linear, acc)
        ac.angular.z = float(yaw_acc)
        pt.transforms, pt.velocities, pt.accelerations = [tf], [tw], [ac]
        dt = int(t_ns - stamp_ns)
        pt.time_from_start.sec, pt.time_from_start.nanosec = dt // 1_000_000_000, dt % 1_000_000_000
        msg.points.append(pt)
    return msg


def decode_reference(msg: MultiDOFJointTrajectory, world_frame: str = WORLD_FRAME) -> list[tuple[int, np.ndarray]]:
    """MultiDOFJointTrajectory → [(t_ns, ReferenceSample array NED)], in time order."""
    if msg.header.frame_id.lstrip("/") != world_frame.lstrip("/"):
        raise MessageError(f"reference frame_id '{msg.header.frame_id}' is not '{world_frame}'")
    if not msg.points:
        raise MessageError("reference has no points")
    base = ns_from_stamp(msg.header.stamp)
    out = []
    for i, pt in enumerate(msg.points):
        if len(pt.transforms) != 1 or len(pt.velocities) != 1 or len(pt.accelerations) != 1:
            raise MessageError(f"reference point {i} must have one transform, velocity and acceleration")
        tf, tw, ac = pt.transforms[0], pt.velocities[0], pt.accelerations[0]
        pos = _finite(f"reference point {i} position", _vec3(tf.translation))
        q = _finite(f"reference point {i} rotation", [tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w])
        if not np.linalg.norm(q) > 0.5:
            raise MessageError(f"reference point {i} rotation is not a unit quaternion")
        vel = _finite(f"reference point {i} velocity", _vec3(tw.linear))
        acc = _finite(f"reference point {i} acceleration", _vec3(ac.linear))
        yr, ya = _finite(f"reference point {i} yaw rate/acc", [tw.angular.z, ac.angular.z])
        t_ns = base + ns_from_stamp(pt.time_from_start)
        out.append((t_ns, frames.wire_to_reference(pos, vel, acc, q, float(yr), float(ya))))
    if any(b[0] < a[0] for a, b in zip(out, out[1:])):
        raise MessageError("reference points are not in time order")
    return out


# --- Command ----------------------------------------------------------------
def encode_command(u: np.ndarray, stamp_ns: int, frame: str = BODY_FRAME) -> JointState:
    """[δ_col δ_lon δ_lat δ_ped] (rad) → JointState, stamped with the odometry sample it answers."""
    msg = JointState()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame
    msg.name = list(INPUT_NAMES)
    msg.position = [float(v) for v in u]
    return msg


def decode_command(msg: JointState) -> tuple[int, np.ndarray]:
    if tuple(msg.name) != INPUT_NAMES:
        raise MessageError(f"command names {list(msg.name)} are not {list(INPUT_NAMES)}")
    if len(msg.position) != 4:
        raise MessageError(f"command has {len(msg.position)} positions, expected 4")
    return ns_from_stamp(msg.header.stamp), _finite("command", msg.position)


def encode_command_array(u: np.ndarray) -> Float64MultiArray:
    """The design card's form: Float64MultiArray, one labelled dimension of 4 (no stamp)."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=",".join(INPUT_NAMES), size=4, stride=4)]
    msg.data = [float(v) for v in u]
    return msg


def decode_command_array(msg: Float64MultiArray) -> np.ndarray:
    if len(msg.layout.dim) != 1 or msg.layout.dim[0].label != ",".join(INPUT_NAMES):
        raise MessageError(f"command array layout must be one dimension labelled {','.join(INPUT_NAMES)}")
    if len(msg.data) != 4:
        raise MessageError(f"command array has {len(msg.data)} values, expected 4")
    return _finite("command array", msg.data)


def encode_clock(stamp_ns: int) -> Clock:
    return Clock(clock=stamp_from_ns(stamp_ns))

