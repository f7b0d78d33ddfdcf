"""The node graph flying on the estimate: with ``--state-source estimate`` (or a parameter
file's ``controller.state_source``) the estimator node runs the EKF on the plant's sensor
topics and the observer and the controller fly on its odometry/filtered; a lockstep run equals
the offline one (the sensors and the EKF in the Python loop, heli_control.sim.state_estimate)
bit for bit in u, to the wire's round-off in x; a realtime run flies on it too."""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

from graph_run import assert_no_orphans, finish, stop
import numpy as np
import pytest
from ros_env import isolated_env

from heli_control.graph import processes
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.run_files import run_metrics
from heli_control.tools import launch_sil
from heli_msgs_py.params.param_file import ParameterError

pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]


def test_the_estimator_runs_only_with_the_estimate_and_the_plant_waits_for_it():
    def args(*argv):
        return launch_sil.build_parser().parse_args(["--mode", "lockstep", *argv])
    estimate = launch_sil.overrides_from(args("--state-source", "estimate"))
    truth = launch_sil.overrides_from(args())
    # the estimator, the trajectory, the monitor and the recorder subscribe the odometry
    assert estimate["/**"]["ros__parameters"]["timing"]["expected_subscribers"] == 4
    assert truth["/**"]["ros__parameters"]["timing"]["expected_subscribers"] == 5
    assert estimate["/**"]["ros__parameters"]["controller"]["state_source"] == "estimate"


def test_a_lockstep_run_on_the_estimate_equals_offline(tmp_path):
    out = tmp_path / "ls"
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--mode", "lockstep",
           "--out", str(out), "--no-record", "--no-analysis", "--state-source", "estimate",
           "--duration", "2", "--control-rate-hz", "200"]
    text = finish(subprocess.Popen(cmd, env=isolated_env(67), stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True,
                                   start_new_session=True), 300)
    assert "estimator" in json.loads((out / "pids.json").read_text()), text
    off = simulate(RunConfig.from_files(duration_s=2.0, control_rate_hz=200.0,
                                        state_source="estimate"), engine="python")
    ts = np.load(out / "timeseries.npz")
    assert json.loads((out / "metrics.json").read_text())["end_reason"] == "completed"
    assert ts["x"].shape == off.x.shape
    assert np.max(np.abs(ts["x"] - off.x)) < 1e-9     # the wire's quaternion round-off
    assert np.array_equal(ts["u"], off.u)
    assert_no_orphans(out)


def test_the_sensor_join_gives_each_sample_the_suites_outputs_whatever_the_order():
    from heli_control.nodes.sensor_join import SensorJoin
    from heli_sim.physics.sensors import SensorSuite
    cfg = RunConfig.from_files(control_rate_hz=200.0, state_source="estimate")
    period = cfg.control_period_ns
    expected, messages = _sensor_messages(cfg, 80)   # past the GNSS latency (20 samples)
    np.random.default_rng(3).shuffle(messages)
    got = []
    join = SensorJoin(SensorSuite(cfg.sensors, cfg.control_rate_hz), period,
                      lambda k, outputs: got.append((k, outputs)))
    for topic, stamp, values in messages:
        assert (join.tick(stamp) if topic is None else join.put(topic, stamp, values)) is None
    assert [k for k, _ in got] == list(range(80))
    for k, outputs in got:
        assert list(outputs) == list(expected[k]), k
        for name, values in outputs.items():
            assert np.array_equal(values, expected[k][name]), (k, name)
    assert join.tick(period // 2) is not None       # off the control grid: refused


def _sensor_messages(cfg, samples: int) -> tuple[dict, list]:
    """The suite's outputs of the first ``samples`` samples of a vehicle at rest, and every
    message the plant publishes for them in its order: (topic or None for the tick, stamp,
    values)."""
    from heli_msgs_py.wire import topics
    from heli_sim.physics.sensors import SensorSuite
    period = cfg.control_period_ns
    suite = SensorSuite(cfg.sensors, cfg.control_rate_hz)
    x, xdot = cfg.x0(), np.zeros(12)
    expected, messages = {}, []
    for k in range(samples):
        expected[k] = suite.sample(k, x, xdot)
        messages.append((None, k * period, None))
        for name, values in expected[k].items():
            stamp = suite.stamp_ns(name, k, period)
            parts = (values[0:3], values[3:6]) if name == "gnss" else (values,)
            messages += [(t, stamp, v) for t, v in zip(topics.SENSOR_TOPICS[name], parts)]
    return expected, messages


def test_realtime_the_next_tick_hands_on_a_sample_with_what_came_and_late_messages_go():
    from heli_control.nodes.sensor_join import SensorJoin
    from heli_msgs_py.wire import topics
    from heli_sim.physics.sensors import SensorSuite
    cfg = RunConfig.from_files(control_rate_hz=200.0, state_source="estimate")
    period = cfg.control_period_ns
    expected, messages = _sensor_messages(cfg, 80)
    lost_imu = (topics.IMU, 30 * period)               # lost: sample 30 goes without an IMU
    late_baro = (topics.BAROMETER, 40 * period)        # comes after sample 41's tick
    skipped = 50                                       # nothing at all (the plant overran)
    sent = [m for m in messages if (m[0], m[1]) != lost_imu and m[1] // period != skipped]
    late = next(m for m in sent if (m[0], m[1]) == late_baro)
    sent.remove(late)
    sent.insert(sent.index((None, 41 * period, None)) + 1, late)
    got = []
    join = SensorJoin(SensorSuite(cfg.sensors, cfg.control_rate_hz), period,
                      lambda k, outputs: got.append((k, outputs)), realtime=True)
    for topic, stamp, values in sent:
        assert (join.tick(stamp) if topic is None else join.put(topic, stamp, values)) is None
    assert [k for k, _ in got] == [k for k in range(80) if k != skipped]
    outputs = dict(got)
    assert "imu" not in outputs[30] and set(outputs[30]) == set(expected[30]) - {"imu"}
    assert "barometer" not in outputs[40] and "magnetometer" in outputs[40]
    for k, out in outputs.items():          # every other sample: the suite's own outputs
        for name, values in out.items():
            assert np.array_equal(values, expected[k][name]), (k, name)
    assert (join.late, join.incomplete) == (1, 2)


def test_a_parameter_files_state_source_starts_the_estimator(tmp_path):
    own = tmp_path / "estimate.yaml"
    own.write_text("/**:\n  ros__parameters:\n    controller:\n      state_source: estimate\n")
    controller_only = tmp_path / "controller.yaml"
    controller_only.write_text("controller:\n  ros__parameters:\n"
                               "    controller.state_source: estimate\n")
    assert processes.state_source([], None) == "truth"            # the schema's default
    assert processes.state_source([own], None) == "estimate"
    assert processes.state_source([controller_only], None) == "estimate"
    assert processes.state_source([own], "truth") == "truth"      # the option wins
    with pytest.raises(ParameterError, match="cannot read"):
        processes.state_source([tmp_path / "missing.yaml"], None)
    refused = subprocess.run([sys.executable, "-m", "heli_control.tools.launch_sil",
                              "--params-file", str(tmp_path / "missing.yaml"),
                              "--out", str(tmp_path / "g")],
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2
    assert "--params-file" in refused.stderr and "missing.yaml" in refused.stderr


def test_a_realtime_run_flies_on_the_estimate(tmp_path):
    out = tmp_path / "rt"
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--mode", "realtime",
           "--out", str(out), "--no-record", "--no-analysis", "--no-visualization",
           "--state-source", "estimate", "--duration", "7"]
    text = finish(subprocess.Popen(cmd, env=isolated_env(68), stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True,
                                   start_new_session=True), 300)
    assert "estimator" in json.loads((out / "pids.json").read_text()), text
    assert "estimator up: mode realtime" in (out / "logs" / "estimator.log").read_text()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["end_reason"] == "completed", text
    # Metrics from 5 s on. Flown on the estimate, the error is the estimate's (the GNSS noise),
    # as offline at the same rate: two orders of magnitude above the truth-fed run's, so a
    # graph flying on the truth fails the lower bound.
    cfg = RunConfig.from_files(duration_s=7.0, control_rate_hz=200.0, state_source="estimate")
    offline = run_metrics(simulate(cfg, engine="python"))
    truth = run_metrics(simulate(cfg.with_(state_source="truth")))["rms_pos_error_m"]
    assert offline["rms_pos_error_m"] > 20 * truth
    assert 0.5 * offline["rms_pos_error_m"] < metrics["rms_pos_error_m"] < (
        2.0 * offline["rms_pos_error_m"])
    # The estimate's own errors, from the estimates the monitor received: as offline's, over
    # (nearly) every sample of the metrics window (t >= 5 s: 401 samples at 200 Hz).
    assert offline["estimate_samples"] == 401
    assert 0.95 * offline["estimate_samples"] <= metrics["estimate_samples"] <= 401
    for key in ("estimate_rms_position_m", "estimate_rms_velocity_m_s"):
        assert 0.5 * offline[key] < metrics[key] < 2.0 * offline[key], key
    assert_no_orphans(out)


def test_a_lockstep_run_on_another_stacks_perfect_estimate_flies_as_on_the_truth(tmp_path):
    """``--no-estimator``: no estimator node of ours; tests/estimate_relay.py, another stack's
    estimator in its own process, publishes each odometry message again on odometry/filtered.
    The observer and the controller fly on it, and the commands are the truth-fed offline
    run's to the bit."""
    env = isolated_env(69)
    relay = subprocess.Popen([sys.executable, str(Path(__file__).parent / "estimate_relay.py"),
                              "lockstep"], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True)
    out = tmp_path / "ext"
    try:
        cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--mode", "lockstep",
               "--out", str(out), "--no-record", "--no-analysis", "--state-source", "estimate",
               "--no-estimator", "--duration", "6", "--control-rate-hz", "200"]
        text = finish(subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                       stderr=subprocess.STDOUT, text=True,
                                       start_new_session=True), 300)
    finally:
        stop(relay)
    assert "estimator" not in json.loads((out / "pids.json").read_text()), text
    off = simulate(RunConfig.from_files(duration_s=6.0, control_rate_hz=200.0), engine="python")
    ts = np.load(out / "timeseries.npz")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["end_reason"] == "completed", text
    assert np.array_equal(ts["u"], off.u)
    # what the monitor measured of the estimate it flew on: the truth through the wire
    assert np.max(np.abs(ts["x_estimate"] - ts["x"])) < 1e-9
    assert metrics["estimate_samples"] == 201 and metrics["estimate_rms_position_m"] == 0.0
    assert_no_orphans(out)


def test_no_estimator_is_for_flying_on_the_estimate_only(tmp_path):
    refused = subprocess.run([sys.executable, "-m", "heli_control.tools.launch_sil",
                              "--no-estimator", "--out", str(tmp_path / "g")],
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2
    assert "--no-estimator: only when flying on the estimate" in refused.stderr
    args = launch_sil.build_parser().parse_args(["--mode", "realtime", "--state-source",
                                                 "estimate", "--no-estimator"])
    # trajectory, monitor, recorder and visualization: another stack's estimator is not waited
    # for (robot_localization subscribes the sensors, not the odometry)
    assert launch_sil.odometry_subscribers(args) == 4
