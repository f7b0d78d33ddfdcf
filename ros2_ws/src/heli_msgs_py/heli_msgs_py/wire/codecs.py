"""numpy ↔ the standard ROS messages of the node graph (odometry, disturbance, reference, command,
fault events).

The frame conventions are those of :mod:`heli_msgs_py.wire.frames`; external setpoints are
decoded in :mod:`heli_msgs_py.wire.setpoint_codecs`. Decoders validate what they read and raise
:class:`MessageError` with the reason (non-finite value, wrong length, wrong names, wrong frame),
so a node can reject a message without an exception escaping its callback.

The serialized forms of the messages every lockstep step carries (odometry, disturbance,
command) are written and read in one pass over a layout fixed by their frame ids: in the running
graph the interpreter meets these functions with cold caches after every hop, where a
field-by-field :class:`~heli_msgs_py.wire.cdr.Writer` or ``Reader`` costs 3-5x its time in a hot
loop. They give the general path's bytes and values (tests/test_cdr.py compares them); bytes
the one pass cannot take are read by the general path, which says what is wrong with them.
"""

from __future__ import annotations

import functools
import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, Transform, Twist
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from heli_msgs_py.wire import cdr, frames
from heli_msgs_py.wire.frames import INPUT_NAMES
from heli_msgs_py.wire.topics import BODY_FRAME, WORLD_FRAME

JOINT_NAME = "heli_reference"
#: At most this many points are read from a serialized reference (a corrupt count is refused).
REFERENCE_MAX_POINTS = 10000


class MessageError(ValueError):
    """A message that cannot be used; the text says why."""


def stamp_from_ns(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def ns_from_stamp(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _finite(name: str, values) -> np.ndarray:
    try:   # a few numbers per message: math is quicker than numpy here
        if all(map(math.isfinite, values)):
            return np.array(values, dtype=float)
    except TypeError:   # not a flat sequence of numbers: numpy says what it is
        pass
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
    """Core state (NED/FRD) → nav_msgs/Odometry: pose in ``odom`` (ENU), twist in ``base_link``
    (FLU)."""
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
    o = msg.pose.pose.orientation
    p, v, w = msg.pose.pose.position, msg.twist.twist.linear, msg.twist.twist.angular
    return _odometry_state(msg.header.frame_id, ns_from_stamp(msg.header.stamp),
                           (p.x, p.y, p.z), (o.x, o.y, o.z, o.w), (v.x, v.y, v.z),
                           (w.x, w.y, w.z), world_frame)


def _is_world(frame_id: str, world_frame: str) -> bool:
    """``frame_id`` is ``world_frame``, or it under a vehicle's tf prefix ("heli1/odom")."""
    frame_id, world_frame = frame_id.lstrip("/"), world_frame.lstrip("/")
    return frame_id == world_frame or frame_id.endswith("/" + world_frame)


def _odometry_state(frame_id: str, stamp_ns: int, pos, q, vel, rates,
                    world_frame: str) -> tuple[int, np.ndarray]:
    """The checks and the conversion shared by both odometry decoders."""
    if not _is_world(frame_id, world_frame):
        raise MessageError(f"odometry frame_id '{frame_id}' is not '{world_frame}'")
    # every node decodes one odometry per step: no numpy on this path
    finite = all(map(math.isfinite, (*pos, *q, *vel, *rates)))
    if not finite:
        pos = _finite("odometry position", pos)
        q = _finite("odometry orientation", q)
    n = math.sqrt(sum(float(c) * float(c) for c in q))
    if abs(n - 1.0) > 1e-6:
        raise MessageError(f"odometry orientation is not a unit quaternion (norm {n:.6g})")
    if not finite:
        _finite("odometry linear velocity", vel)
        _finite("odometry angular velocity", rates)
    return stamp_ns, frames.wire_to_state(pos, q, vel, rates)


def decode_odometry_any(msg, world_frame: str = WORLD_FRAME) -> tuple[int, np.ndarray]:
    """Either decoder: bytes from a raw subscription (fast path) or an Odometry message."""
    if _is_raw(msg):
        return decode_odometry_cdr(msg, world_frame)
    return decode_odometry(msg, world_frame)


def header_stamp(msg, what: str = "message") -> int:
    """The header stamp (ns) of a message that starts with std_msgs/Header, without decoding the
    rest: Odometry, JointState, AccelStamped, MultiDOFJointTrajectory, message or serialized."""
    if _is_raw(msg):
        try:
            return cdr.Reader(msg[:12], what).time()
        except cdr.CdrError as exc:
            raise MessageError(str(exc)) from None
    return ns_from_stamp(msg.header.stamp)


def odometry_stamp(msg) -> int:
    """:func:`header_stamp` of an Odometry."""
    return header_stamp(msg, "odometry")


def encode_odometry_cdr(x: np.ndarray, stamp_ns: int, world_frame: str = WORLD_FRAME,
                        body_frame: str = BODY_FRAME) -> bytes:
    """:func:`encode_odometry`, serialized for ``Publisher.publish``: no Python message."""
    return encode_odometry_tf_cdr(x, stamp_ns, world_frame, body_frame, with_tf=False)[0]


def encode_odometry_tf_cdr(x: np.ndarray, stamp_ns: int, world_frame: str = WORLD_FRAME,
                           body_frame: str = BODY_FRAME,
                           with_tf: bool = True) -> tuple[bytes, bytes | None]:
    """Serialized nav_msgs/Odometry and its tf2_msgs/TFMessage (None without ``with_tf``).

    The TFMessage holds one TransformStamped ``world_frame`` → ``body_frame`` (REP 105 odom →
    base_link) with the odometry's stamp and pose: the frame conversion is done once for both.
    """
    # floats, not numpy scalars: the same operations, the same bits, less time
    wire = frames.state_to_wire_scalars(np.asarray(x, dtype=float).tolist())
    time_field = cdr.time_bytes(stamp_ns)
    odom_frames, tf_frames = _odometry_layout(world_frame, body_frame)
    pose = _POSE.pack(*wire[0:7])   # position (3), orientation (x y z w)
    odom = b"".join((cdr.ENCAPSULATION, time_field, odom_frames, pose, _ZERO_COVARIANCE,
                     _TWIST.pack(*wire[7:13]), _ZERO_COVARIANCE))
    if not with_tf:
        return odom, None
    # transforms: a sequence of one TransformStamped, with the odometry's header, child frame
    # and pose (translation, rotation)
    return odom, b"".join((cdr.ENCAPSULATION, _ONE, time_field, tf_frames, pose))


_ZERO_COVARIANCE = bytes(8 * 36)   # follows 8-aligned doubles: stays aligned
_POSE, _TWIST = cdr.doubles(7), cdr.doubles(6)
_ONE = b"\x01\x00\x00\x00"   # uint32 1


@functools.lru_cache(maxsize=16)
def _odometry_layout(world_frame: str, body_frame: str) -> tuple[bytes, bytes]:
    """The bytes between the stamp and the pose of an Odometry and of its TFMessage (frame ids
    and the padding to the 8-aligned doubles), written by the general Writer."""
    w = cdr.Writer()
    w.time(0)
    w.string(world_frame)
    w.string(body_frame)
    w.align(8)
    t = cdr.Writer()
    t.u32(1)
    t.time(0)
    t.string(world_frame)
    t.string(body_frame)
    t.align(8)
    return bytes(w.buf[12:]), bytes(t.buf[16:])


def _header_end(data: bytes) -> int | None:
    """Where the std_msgs/Header (stamp, frame_id) that starts a serialized message ends, or
    None where the general reader must read the bytes: not plain little-endian CDR, or a
    frame_id without its terminating NUL (the reader's checks, in its order)."""
    if len(data) < 16 or data[0:2] != cdr.ENCAPSULATION[0:2]:
        return None
    n_frame = cdr.read_u32(data, 12)
    return 16 + n_frame if n_frame > 0 else None


def _odometry_fields(data: bytes):
    """(stamp ns, frame_id, pose (7), twist (6)) of serialized Odometry in one pass, or None
    where the general reader must read (or refuse) the bytes: its reads, in the same order."""
    end = _header_end(data)
    if end is None or cdr.aligned(end, 4) + 4 > len(data):
        return None
    child = cdr.aligned(end, 4)
    n_child = cdr.read_u32(data, child)
    pose = cdr.aligned(child + 4 + n_child, 8)
    if n_child == 0 or pose + 8 * (43 + 42) > len(data):
        return None
    return (cdr.read_time(data, 4), data[16:end - 1].decode("utf-8", "replace"),
            _POSE.unpack_from(data, pose), _TWIST.unpack_from(data, pose + 8 * 43))


def decode_odometry_cdr(data: bytes, world_frame: str = WORLD_FRAME) -> tuple[int, np.ndarray]:
    """Serialized nav_msgs/Odometry (raw subscription bytes) → (stamp ns, core state NED/FRD).

    The same checks and conversion as :func:`decode_odometry`, without building
    the Python message: rclpy's deserialisation of an Odometry (two 36-double
    covariances) costs ~170 µs, this ~10 µs, and every node receives one per
    control step. Reads plain little-endian CDR (:mod:`heli_msgs_py.wire.cdr`);
    anything else raises MessageError.
    """
    data = data if isinstance(data, bytes) else bytes(data)
    stamp, frame_id, pose, twist = _odometry_fields(data) or _odometry_fields_read(data)
    return _odometry_state(frame_id, stamp, pose[0:3], pose[3:7], twist[0:3], twist[3:6],
                           world_frame)


def _odometry_fields_read(data: bytes):
    """:func:`_odometry_fields` by the general reader: MessageError where the bytes are
    malformed."""
    try:
        r = cdr.Reader(data, "odometry")
        stamp = r.time()
        frame_id = r.string()
        r.string()                  # child_frame_id (twist frame: FLU base_link)
        pose = r.doubles(7 + 36)    # position (3), orientation xyzw (4), covariance
        twist = r.doubles(6 + 36)   # linear, angular, covariance
    except cdr.CdrError as exc:
        raise MessageError(str(exc)) from None
    return stamp, frame_id, pose[0:7], twist[0:6]


def _is_raw(msg) -> bool:
    return isinstance(msg, (bytes, bytearray, memoryview))


# --- Disturbance ------------------------------------------------------------
def encode_disturbance(d: np.ndarray, stamp_ns: int, frame: str = WORLD_FRAME) -> AccelStamped:
    """[d_V d_Ω] → AccelStamped: linear d_V in ``odom`` ENU, angular d_Ω in ``base_link`` FLU."""
    lin, ang = frames.disturbance_to_wire(d)
    msg = AccelStamped()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame
    _set3(msg.accel.linear, lin)
    _set3(msg.accel.angular, ang)
    return msg


def encode_disturbance_cdr(d: np.ndarray, stamp_ns: int, frame: str = WORLD_FRAME) -> bytes:
    """:func:`encode_disturbance`, serialized."""
    wire = frames.disturbance_to_wire_scalars(np.asarray(d, dtype=float).tolist())
    return b"".join((cdr.ENCAPSULATION, cdr.time_bytes(stamp_ns), _frame_to_doubles(frame),
                     _ACCEL.pack(*wire)))


_ACCEL = cdr.doubles(6)


@functools.lru_cache(maxsize=16)
def _frame_to_doubles(frame: str) -> bytes:
    """A header's frame_id after its stamp, and the padding to the 8-aligned doubles that
    follow it (AccelStamped), written by the general Writer."""
    w = cdr.Writer()
    w.time(0)
    w.string(frame)
    w.align(8)
    return bytes(w.buf[12:])


def _disturbance_fields(data: bytes):
    """(stamp ns, linear (3) and angular (3)) of serialized AccelStamped in one pass, or None
    where the general reader must read (or refuse) the bytes: its reads, in the same order."""
    end = _header_end(data)
    if end is None or cdr.aligned(end, 8) + 48 > len(data):
        return None
    return cdr.read_time(data, 4), _ACCEL.unpack_from(data, cdr.aligned(end, 8))


def _disturbance_fields_read(data: bytes):
    """:func:`_disturbance_fields` by the general reader: MessageError where the bytes are
    malformed."""
    try:
        r = cdr.Reader(data, "disturbance")
        stamp = r.time()
        r.string()
        return stamp, r.doubles(6)
    except cdr.CdrError as exc:
        raise MessageError(str(exc)) from None


def decode_disturbance(msg) -> tuple[int, np.ndarray]:
    """AccelStamped, message or serialized bytes → (stamp ns, [d_V d_Ω] NED/FRD)."""
    if _is_raw(msg):
        data = msg if isinstance(msg, bytes) else bytes(msg)
        stamp, a = _disturbance_fields(data) or _disturbance_fields_read(data)
        if all(map(math.isfinite, a)):
            return stamp, np.array(frames.wire_to_disturbance_scalars(a))
        lin, ang = a[0:3], a[3:6]
    else:
        stamp = ns_from_stamp(msg.header.stamp)
        lin, ang = _vec3(msg.accel.linear), _vec3(msg.accel.angular)
    lin = _finite("disturbance linear", lin)
    ang = _finite("disturbance angular", ang)
    return stamp, frames.wire_to_disturbance(lin, ang)


# --- Reference ----------------------------------------------------------------
def _reference_points(samples: list[tuple[int, np.ndarray]]):
    """Per sample: (t_ns, position + rotation xyzw (7), velocity (6), acceleration (6) twist)."""
    for t_ns, ref in samples:
        pos, vel, acc, yaw, yaw_rate, yaw_acc = frames.reference_to_wire(ref)
        q = frames.yaw_quaternion(yaw)
        yield (t_ns, (*(float(v) for v in pos), *(float(c) for c in q)),
               (*(float(v) for v in vel), 0.0, 0.0, float(yaw_rate)),
               (*(float(v) for v in acc), 0.0, 0.0, float(yaw_acc)))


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
    for t_ns, tf7, tw6, ac6 in _reference_points(samples):
        pt = MultiDOFJointTrajectoryPoint()
        tf, tw, ac = Transform(), Twist(), Twist()
        _set3(tf.translation, tf7[0:3])
        tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = tf7[3:7]
        _set3(tw.linear, tw6[0:3])
        _set3(tw.angular, tw6[3:6])
        _set3(ac.linear, ac6[0:3])
        _set3(ac.angular, ac6[3:6])
        pt.transforms, pt.velocities, pt.accelerations = [tf], [tw], [ac]
        dt = int(t_ns - stamp_ns)
        pt.time_from_start.sec = dt // 1_000_000_000
        pt.time_from_start.nanosec = dt % 1_000_000_000
        msg.points.append(pt)
    return msg


def encode_reference_cdr(samples: list[tuple[int, np.ndarray]], stamp_ns: int,
                         frame: str = WORLD_FRAME) -> bytes:
    """:func:`encode_reference`, serialized."""
    w = cdr.Writer()
    w.time(stamp_ns)
    w.string(frame)
    w.strings((JOINT_NAME,))
    w.u32(len(samples))
    for t_ns, tf7, tw6, ac6 in _reference_points(samples):
        for values in (tf7, tw6, ac6):
            w.u32(1)
            w.doubles(values)
        w.time(int(t_ns - stamp_ns))
    return w.bytes()


def _reference_cdr_points(data) -> tuple[str, int, list]:
    r = cdr.Reader(data, "reference")
    stamp = r.time()
    frame_id = r.string()
    r.strings()                   # joint_names
    points = []
    for _ in range(r.count(REFERENCE_MAX_POINTS)):
        parts = []
        for size in (7, 6, 6):    # transforms, velocities, accelerations
            parts.append([r.doubles(size) for _ in range(r.count(16))])
        points.append((*parts, r.time()))
    return frame_id, stamp, points


def decode_reference(msg, world_frame: str = WORLD_FRAME) -> list[tuple[int, np.ndarray]]:
    """MultiDOFJointTrajectory, message or serialized bytes → [(t_ns, ReferenceSample array
    NED)], in time order."""
    if _is_raw(msg):
        try:
            frame_id, base, points = _reference_cdr_points(msg)
        except cdr.CdrError as exc:
            raise MessageError(str(exc)) from None
    else:
        frame_id, base = msg.header.frame_id, ns_from_stamp(msg.header.stamp)
        points = [([(*_vec3(t.translation),
                     t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w)
                    for t in pt.transforms],
                   [(*_vec3(v.linear), *_vec3(v.angular)) for v in pt.velocities],
                   [(*_vec3(a.linear), *_vec3(a.angular)) for a in pt.accelerations],
                   ns_from_stamp(pt.time_from_start)) for pt in msg.points]
    if not _is_world(frame_id, world_frame):
        raise MessageError(f"reference frame_id '{frame_id}' is not '{world_frame}'")
    if not points:
        raise MessageError("reference has no points")
    out = []
    for i, (tfs, tws, acs, dt_ns) in enumerate(points):
        if len(tfs) != 1 or len(tws) != 1 or len(acs) != 1:
            raise MessageError(f"reference point {i} must have one transform, velocity and "
                               "acceleration")
        tf, tw, ac = tfs[0], tws[0], acs[0]
        if not all(map(math.isfinite, (*tf, *tw[0:3], tw[5], *ac[0:3], ac[5]))):
            # which field: said as the per-field checks say it
            _finite(f"reference point {i} position", tf[0:3])
            _finite(f"reference point {i} rotation", tf[3:7])
            _finite(f"reference point {i} velocity", tw[0:3])
            _finite(f"reference point {i} acceleration", ac[0:3])
            _finite(f"reference point {i} yaw rate/acc", [tw[5], ac[5]])
        q = [float(c) for c in tf[3:7]]
        norm = math.sqrt(sum(c * c for c in q))
        if not 0.5 < norm < 2.0:   # (finite components can still square to infinity)
            raise MessageError(f"reference point {i} rotation is not a unit quaternion "
                               f"(norm {norm:.6g})")
        ref = frames.wire_to_reference(tf[0:3], tw[0:3], ac[0:3], q, float(tw[5]), float(ac[5]))
        out.append((base + dt_ns, ref))
    if any(b[0] < a[0] for a, b in zip(out, out[1:])):
        raise MessageError("reference points are not in time order")
    return out


# --- Command ----------------------------------------------------------------
def encode_command(u: np.ndarray, stamp_ns: int, frame: str = BODY_FRAME) -> JointState:
    """[δ_col δ_lon δ_lat δ_ped] (rad) → JointState, stamped as the odometry sample it answers."""
    msg = JointState()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame
    msg.name = list(INPUT_NAMES)
    msg.position = [float(v) for v in u]
    return msg


def encode_command_cdr(u: np.ndarray, stamp_ns: int, frame: str = BODY_FRAME) -> bytes:
    """:func:`encode_command`, serialized."""
    values = [float(v) for v in u]
    if len(values) == len(INPUT_NAMES):
        before, after = _command_layout(cdr.string_field(frame))
        return b"".join((cdr.ENCAPSULATION, cdr.time_bytes(stamp_ns), before,
                         _POSITIONS.pack(*values), after))
    w = cdr.Writer()
    w.time(stamp_ns)
    w.string(frame)
    w.strings(INPUT_NAMES)
    w.double_seq(values)
    w.u32(0)                      # velocity
    w.u32(0)                      # effort
    return w.bytes()


_POSITIONS = cdr.doubles(len(INPUT_NAMES))


def encode_servo_positions_cdr(s: np.ndarray, stamp_ns: int, frame: str = BODY_FRAME) -> bytes:
    """The servos' positions [col lon lat ped] (rad) at a sample, serialized as a command is
    (:func:`encode_command_cdr`: JointState named INPUT_NAMES, stamped as the sample);
    :func:`decode_command` reads them back."""
    return encode_command_cdr(s, stamp_ns, frame)


@functools.lru_cache(maxsize=16)
def _command_layout(frame_field: bytes) -> tuple[bytes, bytes]:
    """The bytes of our JointState between the stamp and the positions (frame_id, the
    names, the count of positions and the padding to them) and after them (no velocity, no
    effort), for one frame_id (:func:`heli_msgs_py.wire.cdr.string_field`), written by the
    general Writer."""
    w = cdr.Writer()
    w.time(0)
    w.u32(len(frame_field))
    w.raw(frame_field)
    w.strings(INPUT_NAMES)
    w.u32(len(INPUT_NAMES))
    w.align(8)
    before = bytes(w.buf[12:])
    w.u32(0)                      # velocity
    w.u32(0)                      # effort
    return before, bytes(w.buf[12 + len(before):])


def _command_fields(data: bytes):
    """(stamp ns, names, positions (4)) of a serialized JointState laid out as ours (its
    names, four positions, no velocity, no effort; any frame_id) in one pass, or None for the
    general reader."""
    end = _header_end(data)
    if end is None or end > min(len(data), 16 + 256):   # a frame_id of up to 256 bytes
        return None
    before, after = _command_layout(data[16:end])
    positions = 12 + len(before)
    if (len(data) != positions + 8 * len(INPUT_NAMES) + len(after)
            or data[12:positions] != before or not data.endswith(after)):
        return None
    return cdr.read_time(data, 4), INPUT_NAMES, _POSITIONS.unpack_from(data, positions)


def _command_fields_read(data: bytes):
    """(stamp ns, names, positions) of a serialized JointState by the general reader:
    MessageError where the bytes are malformed."""
    try:
        r = cdr.Reader(data, "command")
        stamp = r.time()
        r.string()
        names = tuple(r.strings())
        position = r.double_seq()
        r.double_seq()        # velocity
        r.double_seq()        # effort
    except cdr.CdrError as exc:
        raise MessageError(str(exc)) from None
    return stamp, names, position


def decode_command(msg) -> tuple[int, np.ndarray]:
    """JointState, message or serialized bytes → (stamp ns, [δ_col δ_lon δ_lat δ_ped])."""
    if _is_raw(msg):
        data = msg if isinstance(msg, bytes) else bytes(msg)
        stamp, names, position = _command_fields(data) or _command_fields_read(data)
    else:
        stamp = ns_from_stamp(msg.header.stamp)
        names, position = tuple(msg.name), msg.position
    if names != INPUT_NAMES:
        raise MessageError(f"command names {list(names)} are not {list(INPUT_NAMES)}")
    if len(position) != 4:
        raise MessageError(f"command has {len(position)} positions, expected 4")
    return stamp, _finite("command", position)


def encode_command_array(u: np.ndarray) -> Float64MultiArray:
    """The design card's form: Float64MultiArray, one labelled dimension of 4 (no stamp)."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=",".join(INPUT_NAMES), size=4, stride=4)]
    msg.data = [float(v) for v in u]
    return msg


def encode_command_array_cdr(u: np.ndarray) -> bytes:
    """:func:`encode_command_array`, serialized."""
    w = cdr.Writer()
    w.u32(1)                      # layout.dim: one dimension
    w.string(",".join(INPUT_NAMES))
    w.u32(4)                      # size
    w.u32(4)                      # stride
    w.u32(0)                      # data_offset
    w.double_seq([float(v) for v in u])
    return w.bytes()


def decode_command_array(msg: Float64MultiArray) -> np.ndarray:
    if len(msg.layout.dim) != 1 or msg.layout.dim[0].label != ",".join(INPUT_NAMES):
        raise MessageError("command array layout must be one dimension labelled "
                           f"{','.join(INPUT_NAMES)}")
    if len(msg.data) != 4:
        raise MessageError(f"command array has {len(msg.data)} values, expected 4")
    return _finite("command array", msg.data)


def encode_clock(stamp_ns: int) -> Clock:
    return Clock(clock=stamp_from_ns(stamp_ns))


def encode_clock_cdr(stamp_ns: int) -> bytes:
    """:func:`encode_clock`, serialized."""
    w = cdr.Writer()
    w.time(stamp_ns)
    return w.bytes()


#: The values of a fault event's DiagnosticStatus, besides its name (the fault) and message.
FAULT_EVENT_VALUES = ("k", "t_s", "kind", "cause")


def encode_fault_events(events: list[dict], stamp_ns: int) -> DiagnosticArray:
    """The fault events of one sample (FaultEvent.as_dict() dicts) stamped ``stamp_ns``: one
    DiagnosticStatus each, name the fault, message the detail, WARN for an onset or a change,
    OK for a clearance, values k, t_s, kind and cause."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.status = [DiagnosticStatus(
        level=DiagnosticStatus.OK if e["kind"] == "clear" else DiagnosticStatus.WARN,
        name=str(e["fault"]), message=str(e["detail"]), hardware_id="heli_sil",
        values=[KeyValue(key=k, value=repr(e[k]) if k == "t_s" else str(e[k]))
                for k in FAULT_EVENT_VALUES]) for e in events]
    return msg


def decode_fault_events(msg) -> tuple[int, list[dict]]:
    """(stamp ns, the events as FaultEvent.as_dict() dicts) of :func:`encode_fault_events`'s
    message; MessageError if a status lacks a value or has one that is not a number."""
    events = []
    for s in msg.status:
        values = {kv.key: kv.value for kv in s.values}
        missing = [k for k in FAULT_EVENT_VALUES if k not in values]
        if missing:
            raise MessageError(f"fault event '{s.name}' has no {', '.join(missing)}")
        try:
            k, t_s = int(values["k"]), float(values["t_s"])
        except ValueError:
            raise MessageError(f"fault event '{s.name}': k and t_s must be numbers") from None
        events.append({"k": k, "t_s": t_s, "fault": s.name, "kind": values["kind"],
                       "cause": values["cause"], "detail": s.message})
    return ns_from_stamp(msg.header.stamp), events
