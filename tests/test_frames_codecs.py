"""Frame conventions (REP 103/105) and message codecs: meaning and round trips."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from heli_msgs_py.wire import codecs, frames
from heli_sim.physics.model import rotation_matrix

angles = st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))
vec3 = st.tuples(*[st.floats(-200, 200)] * 3)


def test_world_axes_meaning():
    # North (NED x) is ENU y; down is -up.
    assert np.array_equal(frames.ned_to_enu(np.array([1.0, 0, 0])), [0, 1, 0])
    assert np.array_equal(frames.ned_to_enu(np.array([0, 1.0, 0])), [1, 0, 0])
    assert np.array_equal(frames.ned_to_enu(np.array([0, 0, 1.0])), [0, 0, -1])
    assert np.array_equal(frames.frd_to_flu(np.array([1.0, 2.0, 3.0])), [1, -2, -3])


def test_heading_north_is_enu_yaw_half_pi():
    # A level helicopter facing north (ψ_NED = 0) has its FLU x axis along ENU y.
    q = frames.attitude_ned_to_enu_quaternion(np.array([0.0, 0.0, 0.0]))
    R = frames.quaternion_to_matrix(q)
    assert np.allclose(R[:, 0], [0, 1, 0], atol=1e-15)   # forward = north
    assert np.allclose(R[:, 2], [0, 0, 1], atol=1e-15)   # body up = world up
    assert frames.quaternion_yaw(q) == pytest.approx(math.pi / 2)
    # Facing east (ψ_NED = π/2): ENU yaw 0.
    q = frames.attitude_ned_to_enu_quaternion(np.array([0.0, 0.0, math.pi / 2]))
    assert frames.quaternion_yaw(q) == pytest.approx(0.0, abs=1e-12)


def test_positive_roll_lowers_right_side_in_both_conventions():
    # FRD roll +φ lowers the right side; in FLU the body y axis (left) rises.
    q = frames.attitude_ned_to_enu_quaternion(np.array([0.3, 0.0, 0.0]))
    R = frames.quaternion_to_matrix(q)
    left_axis_world = R[:, 1]
    assert left_axis_world[2] == pytest.approx(math.sin(0.3))


@settings(max_examples=200, deadline=None)
@given(angles, vec3, vec3, vec3)
def test_state_round_trip(euler, pos, vel, rates):
    x = np.array([*pos, *vel, *euler, *rates])
    back = frames.state_through_wire(x)
    dyaw = math.remainder(back[8] - x[8], 2 * math.pi)  # ψ = -π comes back as +π
    assert abs(dyaw) < 1e-12
    back[8] = x[8]
    assert np.allclose(back, x, atol=1e-9, rtol=1e-12)


@settings(max_examples=100, deadline=None)
@given(angles, vec3)
def test_wire_velocity_is_body_frame(euler, vel):
    # nav_msgs/Odometry: the twist is in child_frame_id (base_link, FLU).
    x = np.zeros(12)
    x[3:6], x[6:9] = vel, euler
    _, q, v_flu, _ = frames.state_to_wire(x)
    R_enu_flu = frames.quaternion_to_matrix(q)
    assert np.allclose(R_enu_flu @ v_flu, frames.ned_to_enu(np.array(vel)), atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(angles)
def test_quaternion_matches_paper_rotation(euler):
    R_ned = rotation_matrix(np.array(euler))
    q = frames.attitude_ned_to_enu_quaternion(np.array(euler))
    assert np.allclose(frames.W @ frames.quaternion_to_matrix(q) @ frames.F, R_ned, atol=1e-12)
    assert np.linalg.norm(q) == pytest.approx(1.0)


def test_reference_and_disturbance_round_trip():
    ref = np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3, 0.5, 0.6, -0.7, 0.2, 0.05, -0.01])
    assert np.allclose(frames.reference_through_wire(ref), ref, atol=1e-12)
    d = np.array([0.1, -0.2, 0.3, 1.0, -2.0, 3.0])
    assert np.array_equal(frames.wire_to_disturbance(*frames.disturbance_to_wire(d)), d)


def test_odometry_codec_round_trip_and_frames():
    x = np.array([8.0, 2.0, 1.0, 0.5, -0.2, 0.1, 0.05, -0.1, 0.2, 0.01, 0.02, -0.03])
    msg = codecs.encode_odometry(x, 1_500_000_000)
    assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_link"
    p = msg.pose.pose.position
    assert (p.x, p.y, p.z) == (2.0, 8.0, -1.0)
    stamp, back = codecs.decode_odometry(msg)
    assert stamp == 1_500_000_000
    assert np.allclose(back, x, atol=1e-12)
    # the offline loop sees the same bits
    assert np.array_equal(back, frames.state_through_wire(x))


@settings(max_examples=200, deadline=None)
@given(angles, vec3, vec3, vec3)
def test_what_a_subscriber_decodes_is_state_through_wire_bit_for_bit(euler, pos, vel, rates):
    """The offline loops' fused conversion (on scalars) against the node path: the plant's
    CDR bytes, decoded as the observer and controller decode them."""
    x = np.array([*pos, *vel, *euler, *rates])
    _, back = codecs.decode_odometry_cdr(codecs.encode_odometry_cdr(x, 0))
    np.testing.assert_array_equal(back, frames.state_through_wire(x))
    _, via_message = codecs.decode_odometry(codecs.encode_odometry(x, 0))
    np.testing.assert_array_equal(via_message, back)


@settings(max_examples=200, deadline=None)
@given(angles)
def test_scalar_rotations_are_the_matrix_products(euler):
    """W R F and the quaternion's matrix, written as index swaps and sign flips, against the
    matrix products with the permutations W and F."""
    R = frames.euler_zyx_to_matrix(*euler)
    np.testing.assert_array_equal(R, rotation_matrix(np.array(euler)))
    q = frames.quaternion_of_matrix_scalars(*(frames.W @ R @ frames.F).ravel())
    _, q_wire, _, _ = frames.state_to_wire(np.array([0, 0, 0, 0, 0, 0, *euler, 0, 0, 0]))
    np.testing.assert_allclose(q_wire, q, rtol=0, atol=1e-15)
    Q = frames.quaternion_to_matrix(q_wire)
    _, R_back = frames.enu_quaternion_to_attitude_ned(q_wire)
    np.testing.assert_allclose(R_back, frames.W @ Q @ frames.F, rtol=0, atol=0)
    np.testing.assert_allclose(R_back, R, rtol=0, atol=1e-14)


def test_odometry_rejects_nan_and_wrong_frame():
    msg = codecs.encode_odometry(np.zeros(12), 0)
    msg.pose.pose.position.x = float("nan")
    with pytest.raises(codecs.MessageError, match="non-finite"):
        codecs.decode_odometry(msg)
    msg = codecs.encode_odometry(np.zeros(12), 0)
    msg.header.frame_id = "map"
    with pytest.raises(codecs.MessageError, match="frame_id"):
        codecs.decode_odometry(msg)
    msg = codecs.encode_odometry(np.zeros(12), 0)
    msg.pose.pose.orientation.w = 2.0
    with pytest.raises(codecs.MessageError, match="unit quaternion"):
        codecs.decode_odometry(msg)


def test_command_codec_is_named_and_stamped():
    u = np.array([0.01, -0.02, 0.03, -0.04])
    msg = codecs.encode_command(u, 42)
    assert list(msg.name) == ["delta_col", "delta_lon", "delta_lat", "delta_ped"]
    stamp, back = codecs.decode_command(msg)
    assert stamp == 42 and np.array_equal(back, u)
    msg.name = ["a", "b", "c", "d"]
    with pytest.raises(codecs.MessageError, match="names"):
        codecs.decode_command(msg)
    arr = codecs.encode_command_array(u)
    assert arr.layout.dim[0].label == "delta_col,delta_lon,delta_lat,delta_ped"
    assert np.array_equal(codecs.decode_command_array(arr), u)
    arr.data = [1.0, 2.0]
    with pytest.raises(codecs.MessageError, match="expected 4"):
        codecs.decode_command_array(arr)


def test_reference_codec_horizon():
    base = 2_000_000_000
    samples = [(base + i * 5_000_000, np.arange(12.0) * 0.1 + i) for i in range(3)]
    msg = codecs.encode_reference(samples, base)
    assert msg.header.frame_id == "odom" and len(msg.points) == 3
    back = codecs.decode_reference(msg)
    for (t0, a0), (t1, a1) in zip(samples, back):
        assert t0 == t1
        expected = frames.reference_through_wire(a0)
        assert np.allclose(a1, expected, atol=1e-12)


def test_disturbance_codec():
    d = np.array([0.1, -0.2, 0.3, 1.0, -2.0, 3.0])
    msg = codecs.encode_disturbance(d, 7)
    assert (msg.accel.linear.x, msg.accel.linear.y, msg.accel.linear.z) == (-0.2, 0.1, -0.3)
    assert (msg.accel.angular.x, msg.accel.angular.y, msg.accel.angular.z) == (1.0, 2.0, -3.0)
    assert np.array_equal(codecs.decode_disturbance(msg)[1], d)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e3, 1e3)),
                min_size=0, max_size=8),
       st.one_of(st.just(list(codecs.INPUT_NAMES)),
                 st.lists(st.text(max_size=10), min_size=0, max_size=6)))
def test_the_command_decoder_accepts_exactly_the_well_formed(values, names):
    """Four finite positions under the four input names decode to themselves; anything else
    raises MessageError (and nothing else)."""
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.name = names
    msg.position = values
    well_formed = (tuple(names) == codecs.INPUT_NAMES and len(values) == 4
                   and all(math.isfinite(v) for v in values))
    try:
        _, u = codecs.decode_command(msg)
    except codecs.MessageError:
        assert not well_formed, (names, values)
        return
    assert well_formed and np.array_equal(u, values), (names, values)


# --- the raw (CDR) odometry decoder rejects garbage ---------------------------------------
# (the CDR odometry decoder against the message decoder: tests/test_cdr.py)


@given(st.binary(max_size=600), st.booleans(), st.integers(0, 2 ** 40))
def test_cdr_odometry_decoder_rejects_garbage_with_message_error(data, with_header, stamp):
    # what the plant writes decodes to its stamp and state (a decoder refusing all fails) ...
    x = np.linspace(-1.0, 1.0, 12)
    got_stamp, got = codecs.decode_odometry_cdr(codecs.encode_odometry_cdr(x, stamp))
    assert got_stamp == stamp and np.allclose(got, x, atol=1e-12)
    # ... and garbage raises MessageError only, or decodes to a finite state
    try:
        _, state = codecs.decode_odometry_cdr(b"\x00\x01\x00\x00" + data if with_header
                                              else data)
    except codecs.MessageError:
        return
    assert state.shape == (12,) and np.all(np.isfinite(state))
