"""The serialized (CDR) codecs of the hot path against rclpy's own serialisation.

Encoders: rclpy deserialises our bytes into exactly the message the
message-building encoder gives (for the per-step messages: our bytes are rclpy's
serialisation of it, to the bit). Decoders: our bytes decoder gives exactly what
the message decoder gives on rclpy's serialisation of the same message, errors
included; garbage raises MessageError and nothing else. The one-pass reads of the
per-step messages read what the general reader reads, on our bytes and on bytes
with one byte changed, cut or lengthened.
"""

from __future__ import annotations

import math
import struct

from geometry_msgs.msg import AccelStamped
from hypothesis import example, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from heli_msgs_py.wire import cdr, codecs, frames

finite = st.floats(-1e6, 1e6, allow_nan=False, width=64)
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
stamps = st.integers(0, (2 ** 31 - 1) * 10 ** 9)   # builtin_interfaces/Time: int32 seconds


def states():
    # attitude inside the Euler range the frames module converts ([-pi, pi], pitch away from
    # +-pi/2)
    return st.tuples(st.lists(finite, min_size=3, max_size=3),
                     st.lists(finite, min_size=3, max_size=3),
                     st.tuples(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1)),
                     st.lists(finite, min_size=3, max_size=3)).map(
        lambda t: np.array([*t[0], *t[1], *t[2], *t[3]]))


@settings(max_examples=200, deadline=None)
@given(x=states(), stamp=stamps, frame=st.sampled_from(["odom", "map", "o" * 7, ""]),
       child=st.sampled_from(["base_link", "b", "bl"]))
def test_odometry_bytes_are_rclpy_serialisation_of_the_message(x, stamp, frame, child):
    got = deserialize_message(codecs.encode_odometry_cdr(x, stamp, frame, child), Odometry)
    assert got == codecs.encode_odometry(x, stamp, frame, child)


@settings(max_examples=200, deadline=None)
@given(d=st.lists(finite, min_size=6, max_size=6).map(np.array), stamp=stamps,
       frame=st.sampled_from(["odom", "x", "abc", "abcd"]))
def test_disturbance_bytes_round_trip_both_ways(d, stamp, frame):
    raw = codecs.encode_disturbance_cdr(d, stamp, frame)
    assert deserialize_message(raw, AccelStamped) == codecs.encode_disturbance(d, stamp, frame)
    s, back = codecs.decode_disturbance(
        serialize_message(codecs.encode_disturbance(d, stamp, frame)))
    want = codecs.decode_disturbance(codecs.encode_disturbance(d, stamp, frame))
    assert s == want[0] == stamp and np.array_equal(back, want[1])


@settings(max_examples=200, deadline=None)
@given(u=st.lists(finite, min_size=4, max_size=4).map(np.array), stamp=stamps,
       frame=st.sampled_from(["base_link", "b", "bl", "odom"]))
def test_command_bytes_round_trip_both_ways(u, stamp, frame):
    raw = codecs.encode_command_cdr(u, stamp, frame)
    assert deserialize_message(raw, JointState) == codecs.encode_command(u, stamp, frame)
    s, back = codecs.decode_command(raw)
    assert s == stamp and np.array_equal(back, u)
    arr = codecs.encode_command_array_cdr(u)
    assert deserialize_message(arr, Float64MultiArray) == codecs.encode_command_array(u)


@given(stamp=stamps)
def test_clock_bytes(stamp):
    assert deserialize_message(codecs.encode_clock_cdr(stamp), Clock) == codecs.encode_clock(stamp)


def test_a_time_beyond_int32_seconds_is_refused_by_name():
    from heli_msgs_py.wire.cdr import CdrError
    with pytest.raises(CdrError, match="int32 seconds"):
        codecs.encode_clock_cdr(2 ** 31 * 10 ** 9)


def references():
    sample = st.tuples(st.integers(0, 10 ** 6), st.lists(finite, min_size=9, max_size=9),
                       st.floats(-3.1, 3.1), st.lists(finite, min_size=2, max_size=2))
    return st.lists(sample, min_size=1, max_size=5).map(
        lambda pts: [(1000 * i + dt, np.array([*a, yaw, *yr]))
                     for i, (dt, a, yaw, yr) in enumerate(pts)])


@settings(max_examples=150, deadline=None)
@given(samples=references(), stamp=st.integers(0, 2 ** 40))
def test_reference_bytes_round_trip_both_ways(samples, stamp):
    samples = sorted(((stamp + t, a) for t, a in samples), key=lambda p: p[0])
    msg = codecs.encode_reference(samples, stamp)
    raw = codecs.encode_reference_cdr(samples, stamp)
    assert deserialize_message(raw, MultiDOFJointTrajectory) == msg
    want = codecs.decode_reference(msg)
    got = codecs.decode_reference(serialize_message(msg))
    assert [s for s, _ in got] == [s for s, _ in want]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(got, want))


def marker_shapes():
    """Markers of every type the visualization uses, with 0..40 points, any finite pose."""
    from visualization_msgs.msg import Marker

    from heli_msgs_py.wire.markers import MarkerShape
    floats = st.lists(finite, min_size=3, max_size=3).map(tuple)
    return st.builds(
        MarkerShape, ns=st.sampled_from(["vehicle", "flown_path", "", "a/b"]),
        id=st.integers(-2 ** 31, 2 ** 31 - 1),
        type=st.sampled_from([Marker.ARROW, Marker.CUBE, Marker.LINE_STRIP, Marker.SPHERE_LIST]),
        pose=st.lists(finite, min_size=7, max_size=7).map(tuple), scale=floats,
        color=st.lists(st.floats(0, 1), min_size=4, max_size=4).map(tuple),
        points=st.integers(0, 40).flatmap(
            lambda n: st.lists(finite, min_size=3 * n, max_size=3 * n)).map(
            lambda v: np.array(v, dtype=float).reshape(-1, 3)))


@settings(max_examples=150, deadline=None)
@given(shapes=st.lists(marker_shapes(), max_size=5), stamp=stamps,
       frame=st.sampled_from(["odom", "heli1/odom", ""]))
def test_marker_array_bytes_are_the_message(shapes, stamp, frame):
    from visualization_msgs.msg import MarkerArray

    from heli_msgs_py.wire.markers import marker_array, marker_array_cdr
    msg = marker_array(shapes, stamp, frame)
    raw = marker_array_cdr(shapes, stamp, frame)
    assert deserialize_message(raw, MarkerArray) == msg
    assert len(raw) == len(serialize_message(msg))


def assert_same_outcome(decode_message, decode_bytes, msg, equal) -> None:
    """decode_bytes(rclpy's serialisation of msg) gives what decode_message(msg) gives: the
    value, or the error."""
    try:
        want = decode_message(msg)
    except codecs.MessageError as exc:
        with pytest.raises(codecs.MessageError) as got:
            decode_bytes(serialize_message(msg))
        assert str(got.value) == str(exc)
        return
    assert equal(decode_bytes(serialize_message(msg)), want)


def _same_stamped(a, b) -> bool:
    return a[0] == b[0] and np.array_equal(a[1], b[1])


@settings(max_examples=300, deadline=None)
@given(frame=st.sampled_from(["odom", "/odom", "map", "", "o" * 7]), child=st.text(max_size=9),
       vals=st.lists(any_float, min_size=13, max_size=13),
       sec=st.integers(0, 2 ** 31 - 1), nsec=st.integers(0, 999_999_999), unit=st.booleans())
def test_cdr_odometry_decoder_equals_the_message_decoder(frame, child, vals, sec, nsec, unit):
    m = Odometry()
    m.header.frame_id, m.child_frame_id = frame, child
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    p, o = m.pose.pose.position, m.pose.pose.orientation
    v, w = m.twist.twist.linear, m.twist.twist.angular
    p.x, p.y, p.z, o.x, o.y, o.z, o.w, v.x, v.y, v.z, w.x, w.y, w.z = vals
    if unit and all(math.isfinite(c) for c in vals[3:7]) and any(vals[3:7]):
        n = math.sqrt(sum(c * c for c in vals[3:7]))
        if n > 0 and math.isfinite(n):
            o.x, o.y, o.z, o.w = (c / n for c in vals[3:7])
    assert_same_outcome(codecs.decode_odometry, codecs.decode_odometry_cdr, m, _same_stamped)


@settings(max_examples=200, deadline=None)
@given(names=st.lists(st.sampled_from(list(codecs.INPUT_NAMES) + ["x", ""]), max_size=5),
       values=st.lists(any_float, max_size=6), frame=st.sampled_from(["odom", "base_link"]))
def test_malformed_joint_states_give_the_same_error_from_bytes(names, values, frame):
    m = JointState()
    m.header.frame_id, m.name, m.position = frame, names, values
    assert_same_outcome(codecs.decode_command, codecs.decode_command, m, _same_stamped)


@settings(max_examples=200, deadline=None)
@given(vals=st.lists(any_float, min_size=19, max_size=19), frame=st.sampled_from(["odom", "map"]),
       n_tf=st.integers(0, 2))
# finite quaternion components whose squares overflow: a NaN heading, refused by both paths
@example(vals=[0.0] * 3 + [4.2e204, -4.3e103, -5.7e293, -3.2e14] + [0.0] * 12, frame="odom",
         n_tf=1)
def test_malformed_references_give_the_same_error_from_bytes(vals, frame, n_tf):
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint
    m = MultiDOFJointTrajectory()
    m.header.frame_id = frame
    pt = MultiDOFJointTrajectoryPoint()
    tf, tw, ac = Transform(), Twist(), Twist()
    (tf.translation.x, tf.translation.y, tf.translation.z,
     tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w,
     tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z,
     ac.linear.x, ac.linear.y, ac.linear.z, ac.angular.x, ac.angular.y, ac.angular.z) = vals
    pt.transforms, pt.velocities, pt.accelerations = [tf] * n_tf, [tw], [ac]
    m.points = [pt]
    assert_same_outcome(codecs.decode_reference, codecs.decode_reference, m,
                        lambda a, b: _same_stamped(a[0], b[0]))


#: Each raw decoder with an encoder of what the stack writes for it: (decode, encode(values,
#: stamp), width of the values).
RAW_CODECS = {
    "command": (codecs.decode_command, codecs.encode_command_cdr, 4),
    "disturbance": (codecs.decode_disturbance, codecs.encode_disturbance_cdr, 6),
    "odometry": (codecs.decode_odometry_cdr, codecs.encode_odometry_cdr, 12),
    "reference": (codecs.decode_reference,
                  lambda v, stamp: codecs.encode_reference_cdr([(stamp, v)], stamp), 12),
}


def _well_formed(kind: str, got) -> bool:
    """What a decoder may return: a stamp and finite values of its width (a reference: a list of
    them)."""
    samples = got if kind == "reference" else [got]
    width = RAW_CODECS[kind][2]
    return all(isinstance(stamp, int) and np.asarray(v).shape == (width,)
               and np.all(np.isfinite(v)) for stamp, v in samples)


@given(data=st.binary(max_size=400), with_header=st.booleans(),
       kind=st.sampled_from(sorted(RAW_CODECS)),
       values=st.lists(st.floats(-1.5, 1.5), min_size=12, max_size=12), stamp=stamps)
def test_garbage_is_refused_with_message_error_and_what_the_stack_writes_decodes(
        data, with_header, kind, values, stamp):
    decode, encode, width = RAW_CODECS[kind]
    # What the stack writes decodes (a decoder refusing everything fails here) ...
    good = np.array(values[:width])
    got = decode(encode(good, stamp))
    assert _well_formed(kind, got)
    first = got[0] if kind == "reference" else got
    assert first[0] == stamp
    # ... and bytes that are not a message raise MessageError and nothing else, or decode to
    # a well-formed sample (never a NaN, never another exception).
    try:
        out = decode(b"\x00\x01\x00\x00" + data if with_header else data)
    except codecs.MessageError:
        return
    assert _well_formed(kind, out), out


def test_truncated_messages_are_refused_at_every_length():
    raws = [codecs.encode_odometry_cdr(np.zeros(12), 7), codecs.encode_command_cdr(np.ones(4), 7),
            codecs.encode_disturbance_cdr(np.ones(6), 7),
            codecs.encode_reference_cdr([(7, np.zeros(12)), (8, np.zeros(12))], 7)]
    decoders = [codecs.decode_odometry_cdr, codecs.decode_command, codecs.decode_disturbance,
                codecs.decode_reference]
    for raw, dec in zip(raws, decoders):
        dec(raw)   # whole: fine
        for n in range(len(raw) - 1):
            with pytest.raises(codecs.MessageError):
                dec(raw[:n])


# --- the one-pass layouts of the per-step messages against the general Writer and Reader ------
# (rclpy's serialiser leaves its padding bytes unset, so the bit-for-bit reference of our bytes is
# the general Writer, field by field, on the message encoders' conversions)
def _writer_odometry(x, stamp, world, body):
    pos, q, vel, rates = frames.state_to_wire(x)
    w, t = cdr.Writer(), cdr.Writer()
    w.time(stamp)
    w.string(world)
    w.string(body)
    w.doubles((*pos, *q, *[0.0] * 36))
    w.doubles((*vel, *rates, *[0.0] * 36))
    t.u32(1)
    t.time(stamp)
    t.string(world)
    t.string(body)
    t.doubles((*pos, *q))
    return w.bytes(), t.bytes()


def _writer_disturbance(d, stamp, frame):
    lin, ang = frames.ned_to_enu(d[0:3]), frames.frd_to_flu(d[3:6])
    w = cdr.Writer()
    w.time(stamp)
    w.string(frame)
    w.doubles((*lin, *ang))
    return w.bytes()


def _writer_command(u, stamp, frame):
    w = cdr.Writer()
    w.time(stamp)
    w.string(frame)
    w.strings(codecs.INPUT_NAMES)
    w.double_seq([float(v) for v in u])
    w.u32(0)
    w.u32(0)
    return w.bytes()


def _bits(v):
    """Fields with every float as its bit pattern (NaN and -0.0 compared exactly)."""
    if isinstance(v, float):
        return struct.pack("<d", v)
    if isinstance(v, (tuple, list)):
        return tuple(_bits(c) for c in v)
    return v


def _general(read, data):
    try:
        return read(data)
    except codecs.MessageError:
        return None


def _mutations(raw: bytes, byte: int, cut: int):
    """``raw`` with each of its bytes set to ``byte`` and to 0 (a length or a count of 0), and
    cut or lengthened by a few bytes."""
    for where in range(len(raw)):
        for value in (byte, 0):
            one = bytearray(raw)
            one[where] = value
            yield bytes(one)
    yield raw[:len(raw) + cut] if cut < 0 else raw + bytes(cut)


def _assert_one_pass_reads_as_the_general_reader(fast, read, raw, byte, cut):
    assert fast(raw) is not None   # what the stack writes takes the one pass
    for data in (raw, *_mutations(raw, byte, cut)):
        got = fast(data)
        if got is not None:
            assert _bits(got) == _bits(_general(read, data))


mutation = dict(byte=st.integers(0, 255), cut=st.integers(-9, 9))


@settings(max_examples=100, deadline=None)
@given(x=states(), stamp=stamps,
       names=st.sampled_from([("odom", "base_link"), ("heli1/odom", "heli1/base_link"),
                              ("", "b"), ("o" * 7, "")]), **mutation)
def test_odometry_one_pass_equals_the_general_writer_and_reader(x, stamp, names, byte, cut):
    raw, tf = codecs.encode_odometry_tf_cdr(x, stamp, *names)
    assert (raw, tf) == _writer_odometry(x, stamp, *names)
    _assert_one_pass_reads_as_the_general_reader(
        codecs._odometry_fields, codecs._odometry_fields_read, raw, byte, cut)


@settings(max_examples=100, deadline=None)
@given(d=st.lists(any_float, min_size=6, max_size=6).map(np.array), stamp=stamps,
       frame=st.sampled_from(["odom", "x", "abc", "abcd", ""]), **mutation)
def test_disturbance_one_pass_equals_the_general_writer_and_reader(d, stamp, frame, byte, cut):
    raw = codecs.encode_disturbance_cdr(d, stamp, frame)
    assert raw == _writer_disturbance(d, stamp, frame)
    _assert_one_pass_reads_as_the_general_reader(
        codecs._disturbance_fields, codecs._disturbance_fields_read, raw, byte, cut)
    if np.all(np.isfinite(d)):   # the decoded values, to the bit, as from the message
        from_msg = codecs.decode_disturbance(codecs.encode_disturbance(d, stamp, frame))
        got = codecs.decode_disturbance(raw)
        assert got[0] == from_msg[0] and got[1].tobytes() == from_msg[1].tobytes()


@settings(max_examples=100, deadline=None)
@given(u=st.lists(any_float, min_size=4, max_size=4).map(np.array), stamp=stamps,
       frame=st.sampled_from(["base_link", "b", "bl", "odom", "", "heli1/base_link"]),
       **mutation)
def test_command_one_pass_equals_the_general_writer_and_reader(u, stamp, frame, byte, cut):
    raw = codecs.encode_command_cdr(u, stamp, frame)
    assert raw == _writer_command(u, stamp, frame)
    _assert_one_pass_reads_as_the_general_reader(
        codecs._command_fields, codecs._command_fields_read, raw, byte, cut)
    if np.all(np.isfinite(u)):
        got = codecs.decode_command(raw)
        assert got[0] == stamp and got[1].tobytes() == u.astype(float).tobytes()


def test_the_visualization_publishes_its_markers_as_these_bytes():
    """What the node publishes (from its deque of positions and the goals' JSON lists) is the
    MarkerArray of build_markers: the vehicle, both paths, the goals."""
    from collections import deque

    from visualization_msgs.msg import MarkerArray

    from heli_control.nodes.visualization import build_markers, build_markers_cdr
    flown = deque(np.array([i, 2.0 * i, -0.5]) for i in range(2000))
    reference = deque(np.array([i, 0.0, 1.0]) for i in range(3))
    args = (123_456_789, [1.0, 2.0, 3.0], [0.0, 0.0, 0.38268343, 0.92387953], flown, reference,
            [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    msg = build_markers(*args)
    assert deserialize_message(build_markers_cdr(*args), MarkerArray) == msg
    assert [(m.ns, m.id, len(m.points)) for m in msg.markers] == [
        ("vehicle", 0, 0), ("vehicle", 1, 0), ("flown_path", 0, 2000), ("reference_path", 0, 3),
        ("goals", 0, 2)]
    assert msg.markers[2].points[1999].y == 3998.0 and msg.markers[4].points[1].z == 6.0
    assert msg.markers[0].pose.orientation.z == 0.38268343


def test_marker_points_that_are_not_n_by_3_are_refused_by_name():
    from visualization_msgs.msg import Marker

    from heli_msgs_py.wire.markers import MarkerShape, marker_array, marker_array_cdr
    bad = [MarkerShape("flown_path", 0, Marker.LINE_STRIP, points=np.zeros((3, 2)))]
    for encode in (marker_array, marker_array_cdr):
        with pytest.raises(ValueError, match=r"'flown_path' 0: points must be \(n, 3\)"):
            encode(bad, 0, "odom")
