"""The shipped robot_localization configuration (heli_control/config/robot_localization.yaml)
stays true to the stack it is written for: its topics are the plant's sensor topics, its frames
the vehicle's, its initial state the default plant start in ENU (REP 103/105), its rates and
its gravity the sensors' and Table 1's, its filter's rate the realtime control rate, its lag
history longer than the GNSS latency, and its vectors the length robot_localization's 15-element
state needs (ros_filter.cpp's STATE_SIZE).
robot_localization itself is not on PyPI: these are the checks that need none of it."""

from pathlib import Path

import numpy as np
import yaml

from heli_control.sim.config import RunConfig
from heli_msgs_py.params.timing import REALTIME
from heli_msgs_py.wire import frames, topics

CONFIG = (Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "heli_control" / "config"
          / "robot_localization.yaml")
STATE_SIZE = 15      # x y z, roll pitch yaw, vx vy vz, vroll vpitch vyaw, ax ay az


def _nodes() -> dict:
    return {name: body["ros__parameters"] for name, body in
            yaml.safe_load(CONFIG.read_text()).items()}


def test_the_filter_reads_the_plants_topics_in_the_vehicles_frames():
    ekf = _nodes()["ekf_filter_node"]
    assert ekf["imu0"] == topics.IMU
    assert (ekf["odom_frame"], ekf["world_frame"], ekf["base_link_frame"]) == (
        "odom", "odom", "base_link")
    assert ekf["publish_tf"] is False          # the plant broadcasts odom -> base_link
    for key in ("imu0_config", "odom0_config", "initial_state", "initial_estimate_covariance"):
        assert len(ekf[key]) == STATE_SIZE, key
    # the IMU gives rates and specific force (no orientation: covariance[0] = -1), the GNSS
    # odometry the position only
    assert np.flatnonzero(ekf["imu0_config"]).tolist() == [9, 10, 11, 12, 13, 14]
    assert np.flatnonzero(ekf["odom0_config"]).tolist() == [0, 1, 2]


def test_the_initial_state_is_the_default_plant_start_in_enu():
    cfg = RunConfig.from_files()
    ekf = _nodes()["ekf_filter_node"]
    x0 = cfg.x0()
    assert np.allclose(ekf["initial_state"][0:3], frames.ned_to_enu(x0[0:3]), atol=1e-7)
    assert ekf["initial_state"][5] == np.float64(
        round(frames.yaw_ned_to_enu(float(x0[8])), 7))
    assert np.allclose(ekf["initial_state"][3:5], 0.0) and np.allclose(x0[6:8], 0.0)
    assert ekf["gravitational_acceleration"] == cfg.plant_params.gravity_m_s2


def test_rates_and_lag_follow_the_sensors():
    sensors = RunConfig.from_files().sensors
    nodes = _nodes()
    # flown on in realtime: one estimate per control period (the observer steps once per
    # estimate)
    assert nodes["ekf_filter_node"]["frequency"] == REALTIME["timing.control_rate_hz"]
    assert nodes["navsat_transform_node"]["frequency"] == sensors.gnss.rate_hz
    assert nodes["ekf_filter_node"]["smooth_lagged_data"] is True
    assert nodes["ekf_filter_node"]["history_length"] > sensors.gnss.latency_s
