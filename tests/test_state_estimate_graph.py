"""The node graph flying on the estimate: with ``--state-source estimate`` the estimator node
runs the EKF on the plant's sensor topics and the observer and the controller fly on its
odometry/filtered; a lockstep run equals the offline one (the sensors and the EKF in the
Python loop, heli_control.sim.state_estimate) bit for bit in u, to the wire's round-off in x."""

from __future__ import annotations

import json
import subprocess
import sys

from graph_run import assert_no_orphans, finish
import numpy as np
import pytest
from ros_env import isolated_env

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.tools import launch_sil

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
    from heli_msgs_py.wire import topics
    from heli_sim.physics.sensors import SensorSuite
    cfg = RunConfig.from_files(control_rate_hz=200.0, state_source="estimate")
    period = cfg.control_period_ns
    suite = SensorSuite(cfg.sensors, cfg.control_rate_hz)
    x, xdot = cfg.x0(), np.zeros(12)
    expected, messages = {}, []
    for k in range(80):           # past the GNSS latency (20 samples at 200 Hz)
        expected[k] = suite.sample(k, x, xdot)
        messages.append((None, k * period, None))
        for name, values in expected[k].items():
            stamp = suite.stamp_ns(name, k, period)
            parts = (values[0:3], values[3:6]) if name == "gnss" else (values,)
            messages += [(t, stamp, v) for t, v in zip(topics.SENSOR_TOPICS[name], parts)]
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
