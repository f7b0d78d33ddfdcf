"""The plant's sensor topics: their codecs (REP 145 frames, the models' covariances) and a
recorded lockstep run whose bag holds them at their rates, equal to an offline run's samples.

The codecs' round trip is exact: FRD ↔ FLU only changes signs, and the GNSS values travel as
they are. The recorded run (2 s at 200 Hz, every sensor on at IMU 200, GNSS 10, barometer 50
and magnetometer 50 Hz, the defaults) is read back with rosbags, which shares no code with the
recorder or the codecs, and equals the offline run's ``sensor_columns`` bit for bit.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

from graph_run import finish, rosbags_messages
import numpy as np
import pytest
from ros_env import isolated_env

from heli_msgs_py.wire import sensor_codecs as wire
from heli_msgs_py.wire import topics
from heli_sim.physics import sensors as S
from heli_sim.physics.model import HelicopterParams, initial_state

DURATION_S = 2.0
RATE_HZ = 200.0
N_SAMPLES = int(DURATION_S * RATE_HZ) + 1
BODY, WORLD = "heli1/base_link", "heli1/odom"



def _rest_sample():
    """A suite of the default sensors and one sample of each at rest, level (k = 0)."""
    suite = S.SensorSuite(S.SensorsConfig(), RATE_HZ)
    x = initial_state((0.0, 0.0, -10.0), (0.0, 0.0, 0.0))
    xdot = np.zeros(12)    # at rest: V̇ = 0, the specific force is -g e3 (FRD)
    suite.sensors["gnss"].delay_samples = 0    # the first fix out at once
    return suite, suite.sample(0, x, xdot)


def test_imu_round_trip_rep145_flu_g_up_at_rest():
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Imu
    suite, out = _rest_sample()
    imu = suite.sensors["imu"]
    data = wire.encode_imu_cdr(out["imu"], 7_250_000_000, BODY,
                               imu.angular_velocity_covariance(),
                               imu.linear_acceleration_covariance())
    got = wire.decode_imu(data)
    assert got.stamp_ns == 7_250_000_000 and got.frame_id == BODY
    np.testing.assert_array_equal(got.values, out["imu"])
    assert got.fields["orientation_covariance"] == S.ORIENTATION_NOT_PROVIDED
    assert got.fields["orientation_covariance"][0] == -1.0
    assert got.fields["angular_velocity_covariance"] == imu.angular_velocity_covariance()
    assert got.fields["linear_acceleration_covariance"] == imu.linear_acceleration_covariance()
    msg = deserialize_message(data, Imu)     # rclpy reads the bytes as sensor_msgs/Imu
    g = HelicopterParams().gravity_m_s2
    # REP 145: FLU, +g up at rest (noise std about 0.06 m/s² at 200 Hz)
    assert abs(msg.linear_acceleration.z - g) < 0.5 and abs(msg.linear_acceleration.x) < 0.5
    assert msg.linear_acceleration.y == -out["imu"][4]
    assert msg.angular_velocity.z == -out["imu"][2]
    # and the decoder reads rclpy's serialization and its message object alike
    for again in (serialize_message(msg), msg):
        np.testing.assert_array_equal(wire.decode_imu(again).values, out["imu"])


def test_gnss_fix_and_velocity_round_trip():
    from geometry_msgs.msg import TwistWithCovarianceStamped
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import NavSatFix, NavSatStatus
    suite, out = _rest_sample()
    gnss = suite.sensors["gnss"]
    fix = wire.decode_navsatfix(wire.encode_navsatfix_cdr(out["gnss"], 5, BODY,
                                                          gnss.position_covariance()))
    np.testing.assert_array_equal(fix.values, out["gnss"][0:3])
    assert fix.frame_id == BODY and fix.stamp_ns == 5
    assert fix.fields["status"] == NavSatStatus.STATUS_FIX == wire.STATUS_FIX
    assert fix.fields["service"] == NavSatStatus.SERVICE_GPS == wire.SERVICE_GPS
    assert (fix.fields["position_covariance_type"]
            == NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN == S.COVARIANCE_TYPE_DIAGONAL_KNOWN)
    h, v = gnss.noise_std[0] ** 2, gnss.noise_std[2] ** 2    # ENU: east, north, up
    assert fix.fields["position_covariance"] == (h, 0, 0, 0, h, 0, 0, 0, v)
    data = wire.encode_gnss_velocity_cdr(out["gnss"][3:6], 5, WORLD, gnss.velocity_covariance())
    vel = wire.decode_gnss_velocity(data)
    np.testing.assert_array_equal(vel.values, out["gnss"][3:6])
    assert vel.frame_id == WORLD and vel.fields["covariance"] == gnss.velocity_covariance()
    assert vel.fields["angular"] == (0.0, 0.0, 0.0)
    msg = deserialize_message(data, TwistWithCovarianceStamped)
    assert msg.twist.twist.linear.x == out["gnss"][3]          # east
    np.testing.assert_array_equal(wire.decode_gnss_velocity(msg).values, out["gnss"][3:6])
    assert deserialize_message(wire.encode_navsatfix_cdr(out["gnss"], 5, BODY,
                                                         gnss.position_covariance()),
                               NavSatFix).latitude == out["gnss"][0]


def test_barometer_and_magnetometer_round_trip():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import FluidPressure, MagneticField
    suite, out = _rest_sample()
    baro, mag = suite.sensors["barometer"], suite.sensors["magnetometer"]
    data = wire.encode_fluid_pressure_cdr(out["barometer"][0], 9, BODY, baro.variance())
    got = wire.decode_fluid_pressure(data)
    np.testing.assert_array_equal(got.values, out["barometer"])
    assert got.fields["variance"] == baro.variance() and got.frame_id == BODY
    assert deserialize_message(data, FluidPressure).fluid_pressure == out["barometer"][0]
    data = wire.encode_magnetic_field_cdr(out["magnetometer"], 9, BODY, mag.covariance())
    got = wire.decode_magnetic_field(data)
    np.testing.assert_array_equal(got.values, out["magnetometer"])
    assert got.fields["magnetic_field_covariance"] == mag.covariance()
    msg = deserialize_message(data, MagneticField)
    # FLU: level and heading north, the field's down component is -z
    assert msg.magnetic_field.z == -out["magnetometer"][2] and msg.magnetic_field.z < 0


def test_a_malformed_sensor_message_is_refused():
    from heli_msgs_py.wire.codecs import MessageError
    data = wire.encode_fluid_pressure_cdr(float("nan"), 9, BODY, 4.0)
    with pytest.raises(MessageError, match="non-finite"):
        wire.decode_fluid_pressure(data)
    with pytest.raises(MessageError, match="truncated"):
        wire.decode_imu(wire.encode_fluid_pressure_cdr(1.0, 9, BODY, 4.0))


# --- a recorded lockstep run -------------------------------------------------------------

SENSOR_TOPIC_TYPES = {
    "/" + topics.IMU: "sensor_msgs/msg/Imu", "/" + topics.GNSS_FIX: "sensor_msgs/msg/NavSatFix",
    "/" + topics.GNSS_VELOCITY: "geometry_msgs/msg/TwistWithCovarianceStamped",
    "/" + topics.BAROMETER: "sensor_msgs/msg/FluidPressure",
    "/" + topics.MAGNETOMETER: "sensor_msgs/msg/MagneticField"}


def _offline_config():
    from heli_control.sim.config import RunConfig
    return RunConfig.from_files(duration_s=DURATION_S, control_rate_hz=RATE_HZ)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("sensors") / "run"
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--mode", "lockstep",
           "--duration", str(DURATION_S), "--control-rate-hz", str(RATE_HZ), "--out", str(out),
           "--no-analysis"]
    p = subprocess.Popen(cmd, env=isolated_env(83), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True)
    log = finish(p, 240)
    bag = Path(out) / "bag"
    from rosbags.rosbag2 import Reader
    with Reader(bag) as r:
        types = {c.topic: c.msgtype for c in r.connections}
    messages: dict[str, list] = {}
    for topic, _t, msg in rosbags_messages(bag):
        messages.setdefault(topic, []).append(msg)
    return {"types": types, "messages": messages, "log": log, "bag": bag}


@pytest.mark.ros
def test_the_bag_holds_the_five_sensor_topics_at_their_rates(recorded):
    suite = S.SensorSuite(_offline_config().sensors, RATE_HZ)
    for topic, msgtype in SENSOR_TOPIC_TYPES.items():
        assert recorded["types"].get(topic) == msgtype, (topic, recorded["types"])
    for name in S.SENSOR_NAMES:
        due = sum(1 for k in range(N_SAMPLES) if name in suite.due(k))
        late = suite.sensors[name].delay_samples if name == "gnss" else 0
        for topic in topics.SENSOR_TOPICS[name]:
            assert len(recorded["messages"]["/" + topic]) == due - late, topic
    # 2 s at 200 Hz: IMU 401, GNSS 21 measured, the last 0.1 s not yet delivered: 20; 101, 101
    assert [len(recorded["messages"]["/" + t]) for t in
            (topics.IMU, topics.GNSS_FIX, topics.BAROMETER, topics.MAGNETOMETER)] == [
        401, 20, 101, 101]


_DECODERS = {topics.IMU: wire.decode_imu, topics.GNSS_FIX: wire.decode_navsatfix,
             topics.GNSS_VELOCITY: wire.decode_gnss_velocity,
             topics.BAROMETER: wire.decode_fluid_pressure,
             topics.MAGNETOMETER: wire.decode_magnetic_field}


def _bag_columns(messages: dict) -> dict[str, np.ndarray]:
    """``sensor_<name>`` rows [stamp s, values] as the offline run's, from the decoded bag;
    each message's frame checked."""
    def rows(topic: str, frame: str):
        out = []
        for msg in messages["/" + topic]:
            r = _DECODERS[topic](msg)
            assert r.frame_id == frame, (topic, r.frame_id)
            out.append((r.stamp_ns * 1e-9, *r.values))
        return np.array(out)

    fix, vel = rows(topics.GNSS_FIX, "base_link"), rows(topics.GNSS_VELOCITY, "odom")
    np.testing.assert_array_equal(fix[:, 0], vel[:, 0])
    return {"sensor_imu": rows(topics.IMU, "base_link"),
            "sensor_gnss": np.hstack((fix, vel[:, 1:])),
            "sensor_barometer": rows(topics.BAROMETER, "base_link"),
            "sensor_magnetometer": rows(topics.MAGNETOMETER, "base_link")}


@pytest.mark.ros
def test_the_bag_equals_the_offline_runs_sensor_samples(recorded):
    from heli_control.sim.engines import simulate
    from heli_control.sim.sensor_run import sensor_columns
    offline = sensor_columns(simulate(_offline_config(), engine="python"))
    bag = _bag_columns(recorded["messages"])
    assert set(offline) == set(bag)
    for name, rows in offline.items():
        assert bag[name].shape == rows.shape, name
        # exactly: the codecs add no round-off (FRD ↔ FLU changes signs, the GNSS values
        # travel as they are) and the lockstep flight is the offline one, bit for bit
        np.testing.assert_array_equal(bag[name], rows, err_msg=name)


@pytest.mark.ros
def test_the_plant_says_at_which_rate_a_sensor_off_the_control_grid_samples(tmp_path):
    from heli_control.graph.processes import node_command
    f = tmp_path / "sensors_off_grid.yaml"
    f.write_text("/**:\n  ros__parameters:\n    timing:\n      control_rate_hz: 1000.0\n"
                 "      lockstep_timeout_s: 1.0\n"
                 "    sensors:\n      imu:\n        rate_hz: 300.0\n")
    # alone, the plant waits for its subscribers, then gives up after the lockstep timeout
    r = subprocess.run([*node_command("heli_sim", "plant"), "--ros-args", "--params-file",
                        str(f)], env=isolated_env(84), capture_output=True, text=True,
                       timeout=60)
    assert ("sensors.imu.rate_hz: 300 Hz does not divide the control rate 1000 Hz: it samples "
            "at 333.333 Hz") in r.stderr, (r.returncode, r.stderr)


@pytest.mark.ros
def test_the_report_draws_the_bags_sensors_against_the_truth(recorded, tmp_path):
    from heli_control.recording import analysis, figures
    from heli_control.sim.engines import simulate
    from heli_control.sim.sensor_run import sensor_columns
    run = analysis.load_bag(recorded["bag"])
    offline = sensor_columns(simulate(_offline_config(), engine="python"))
    for name, rows in (("imu", "sensor_imu"), ("barometer", "sensor_barometer"),
                       ("magnetometer", "sensor_magnetometer")):
        np.testing.assert_array_equal(run.sensors[name], offline[rows], err_msg=name)
    np.testing.assert_array_equal(run.sensors["gnss_fix"], offline["sensor_gnss"][:, :4])
    path = figures.fig7_sensors(run, tmp_path)
    axes = figures.DRAWN[path.name]["axes"]
    assert [a["ylabel"] for a in axes] == ["body rates FRD [rad/s]", "height above origin [m]",
                                           "field FRD [µT]"]
    # each sensor's samples over the truth: three rates, GNSS and barometer over the height,
    # three field components
    assert [a["lines"] for a in axes] == [6, 3, 6]
