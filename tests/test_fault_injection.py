"""Fault injection over DDS: the real nodes as processes, each fault of the catalogue injected, the
documented behaviour asserted (run survives or ends with its report, nothing non-finite published,
no process left, the bag readable by an independent reader), plus malformed input, restarts and bad
parameter files."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time
import warnings

from graph_run import assert_no_orphans, finish, rosbags_messages, wait_until_flying
import numpy as np
import pytest
from ros_env import isolated_env
import yaml

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import FAULTS
from heli_sim.physics.faults import FaultConfig

#: Realtime over DDS on a shared 2-core machine: a stall of another job (or a slow discovery) can
#: lose the run whatever the code does; such a test is run once more before it counts as failed.
TIMING_SENSITIVE = pytest.mark.flaky(reruns=1)

pytestmark = pytest.mark.timeout(600)


def _launch(out: Path, *args: str, offset: int, faults: dict | None = None, record: bool = True):
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--out", str(out),
           "--no-analysis", *args]
    if not record:
        cmd.append("--no-record")
    if faults is not None:
        out.mkdir(parents=True, exist_ok=True)
        f = out.parent / f"{out.name}_faults.yaml"
        f.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"faults": faults}}}))
        cmd += ["--params-file", str(f)]
    return subprocess.Popen(cmd, env=isolated_env(offset), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _read_bag(bag: Path) -> dict[str, list]:
    """Every message of the bag by topic, deserialised by rosbags (an implementation independent of
    rclpy)."""
    got: dict[str, list] = {}
    for topic, _, m in rosbags_messages(bag):
        got.setdefault(topic, []).append(m)
    return got


def _assert_bag_finite(msgs: dict[str, list]) -> None:
    for m in msgs["/odometry"]:
        p, o = m.pose.pose.position, m.pose.pose.orientation
        v, w = m.twist.twist.linear, m.twist.twist.angular
        assert all(math.isfinite(a) for a in (p.x, p.y, p.z, o.x, o.y, o.z, o.w,
                                              v.x, v.y, v.z, w.x, w.y, w.z))
    for m in msgs["/command/actuators"]:
        assert np.all(np.isfinite(m.position)), "a non-finite command was published"


def _diagnostics(msgs: dict[str, list], node: str) -> dict[str, str]:
    """The key/values of the last DiagnosticStatus ``node`` published."""
    last = [s for a in msgs.get("/diagnostics", []) for s in a.status if s.name == node]
    assert last, f"no diagnostics from {node}"
    return {kv.key: kv.value for kv in last[-1].values}


def _short(fault: str) -> dict:
    """The catalogue's fault, with its onset moved into a 3 s run."""
    f = dict(FAULTS[fault][0])
    if "gust_start_s" in f and f["gust_type"] != "dryden":
        f["gust_start_s"] = 1.0
    if "actuator_stuck_at_s" in f:
        f["actuator_stuck_at_s"] = 1.0
    if "actuator_saturation_rad" in f:
        f["actuator_saturation_rad"] = 0.005   # |delta_col| < 0.06 rad in the first seconds
    return f


def test_lockstep_with_faults_equals_offline(tmp_path):
    """The plant node applies the faults exactly as the offline loop: same true states to
    round-off."""
    faults = {"seed": 7, "odometry_noise_std": [0.01, 0.02, 0.002, 0.01],
              "odometry_delay_s": 0.004, "odometry_drop_rate": 0.1, "command_drop_rate": 0.1,
              "command_delay_s": 0.002, "gust_type": "one_minus_cos", "gust_start_s": 0.5,
              "gust_duration_s": 1.0, "gust_amplitude_m_s2": [1.0, 2.0, 0.5],
              "plant_mass_factor": 1.1, "plant_inertia_factor": 0.9}
    out = tmp_path / "ls"
    text = finish(_launch(out, "--seed", "1", "--duration", "2", offset=41, faults=faults,
                          record=False), 300)
    ts = np.load(out / "timeseries.npz")
    fault_config = FaultConfig.from_parameters({f"faults.{k}": v for k, v in faults.items()})
    cfg = RunConfig.from_files(seed=1, duration_s=2.0, faults=fault_config)
    off = simulate(cfg)
    assert off.end_reason == "completed"
    assert ts["x"].shape == off.x.shape, text
    assert np.max(np.abs(ts["x"] - off.x)) < 1e-9
    assert np.max(np.abs(ts["u"] - off.u)) < 1e-9
    m = json.loads((out / "metrics.json").read_text())
    assert m["plant_end"]["odometry_dropped"] == off.fault_counts["odometry_dropped"] > 0
    assert m["plant_end"]["commands_dropped"] == off.fault_counts["commands_dropped"] > 0
    assert_no_orphans(out)


@pytest.mark.parametrize("fault", [f for f in FAULTS if f != "none"])
def test_each_fault_over_dds(tmp_path, fault):
    out = tmp_path / fault
    offset = 42 + list(FAULTS).index(fault)
    text = finish(_launch(out, "--seed", "1", "--duration", "3", "--control-rate-hz", "200",
                          offset=offset, faults=_short(fault)), 300)
    m = json.loads((out / "metrics.json").read_text())
    # Documented behaviour (README fault table): a stuck cyclic loses the vehicle, reported as
    # such; every other fault of the catalogue is flown through.
    if fault == "lateral_cyclic_stuck":
        assert m["plant_end"]["state"] in ("done", "lost"), text
        assert (m["end_reason"] == "completed"
                or m["end_reason"].startswith("diverged")), m["end_reason"]
    else:
        assert m["plant_end"]["state"] == "done", text
        assert m["end_reason"] == "completed", m["end_reason"]
    assert m["plant_end"]["faults"] == FaultConfig.from_parameters(
        {f"faults.{k}": v for k, v in _short(fault).items()}).active()
    msgs = _read_bag(out / "bag")
    _assert_bag_finite(msgs)
    diag = _diagnostics(msgs, "/plant")
    # the fault is in the bag
    assert json.loads(diag["faults"]) == FaultConfig.from_parameters(
        {f"faults.{k}": v for k, v in _short(fault).items()}).active()
    if fault == "gust_1_cos":   # the analysis of the bag alone shows the fault
        from heli_control.recording import analysis
        report = analysis.analyze([out / "bag"], out / "analysis")
        text = (out / "analysis" / "report.md").read_text()
        assert "## Faults injected" in text and "| gust | one_minus_cos" in text, text[:2000]
        assert report.runs[0].metrics["faults"]["active"] == m["plant_end"]["faults"]
    if FaultConfig.from_parameters(
            {f"faults.{k}": v for k, v in _short(fault).items()}).affects_measurement:
        # The truth is in the bag next to what the sensors gave, sample for sample at the end of
        # the run.
        truth = [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec
                 for m in msgs["/ground_truth/odometry"]]
        odom = [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in msgs["/odometry"]]
        assert truth and set(truth) <= set(odom) and truth[-1] == odom[-1]
    assert_no_orphans(out)


def test_violent_gust_ends_with_vehicle_lost_report(tmp_path):
    out = tmp_path / "lost"
    faults = {"gust_type": "step", "gust_start_s": 0.5, "gust_duration_s": 10.0,
              "gust_amplitude_m_s2": [0.0, 60.0, 0.0]}
    text = finish(_launch(out, "--seed", "1", "--duration", "6", "--control-rate-hz", "200",
                          "--no-disturbance", offset=60, faults=faults), 300)
    m = json.loads((out / "metrics.json").read_text())
    assert m["diverged"] or m["end_reason"].startswith("infeasible"), text
    assert m["t_end_s"] < 6.0
    msgs = _read_bag(out / "bag")
    _assert_bag_finite(msgs)
    assert_no_orphans(out)


ROGUE = r"""
import math, sys, time, rclpy
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from heli_msgs_py.wire import topics

rclpy.init()
n = rclpy.create_node('rogue')
po = n.create_publisher(Odometry, topics.ODOMETRY, topics.REALTIME_QOS)
pc = n.create_publisher(JointState, topics.COMMAND, topics.REALTIME_QOS)
t_end = time.monotonic() + float(sys.argv[1])
i = 0
while time.monotonic() < t_end:
    o = Odometry()
    o.header.frame_id = 'odom'
    o.pose.pose.position.x = math.nan
    o.pose.pose.orientation.w = 1.0
    names = ['delta_col', 'delta_lon', 'delta_lat', 'delta_ped']
    pc.publish(JointState(name=names, position=[math.nan, 0.0, 0.0, 0.0]))
    pc.publish(JointState(name=names, position=[5.0, 0.0, 0.0, 0.0]))
    pc.publish(JointState(name=['a', 'b'], position=[0.0, 0.0]))
    po.publish(o)
    rclpy.spin_once(n, timeout_sec=0.05)
    i += 1
n.destroy_node(); rclpy.shutdown()
"""


@TIMING_SENSITIVE
def test_malformed_messages_rejected_counted_and_the_run_goes_on(tmp_path):
    out = tmp_path / "rogue"
    # Without the compounded disturbance: what is tested is the rejection, not the slalom under
    # seed 1 in realtime, which a busy machine can lose on its own (late timer ticks).
    # 16 s: if discovery is slow at the start (seconds, now and then), the controller's first
    # odometry comes late and it rejoins the slalom (up to 10 s); the rejections are tested, and
    # that the vehicle flies on.
    p = _launch(out, "--mode", "realtime", "--seed", "1", "--duration", "16", "--no-disturbance",
                offset=61)
    wait_until_flying(out)
    rogue = subprocess.run([sys.executable, "-c", ROGUE, "5"], env=isolated_env(61),
                           capture_output=True, text=True, timeout=120)
    assert rogue.returncode == 0, rogue.stderr
    finish(p, 180)
    m = json.loads((out / "metrics.json").read_text())
    assert m["plant_end"]["state"] == "done" and not m["diverged"]
    msgs = _read_bag(out / "bag")
    plant = _diagnostics(msgs, "/plant")
    assert int(plant["rejected/command/actuators"]) > 0
    reasons = " ".join(k for k in plant if k.startswith("reason/"))
    assert "non-finite" in reasons or "finite" in reasons
    assert "out of range" in reasons
    assert int(_diagnostics(msgs, "/controller")["rejected/odometry"]) > 0
    assert int(_diagnostics(msgs, "/observer")["rejected/odometry"]) > 0
    # The good commands (the controller's) kept the vehicle on the slalom: on it at the end.
    assert m["final_pos_error_m"] < 0.3, m["final_pos_error_m"]
    assert_no_orphans(out)


def _kill_and_restart(launcher, out: Path, node: str, offset: int, down_s: float) -> None:
    """2 s after the plant flies, SIGKILL ``node``; after ``down_s`` start it again exactly as the
    launcher did (DIR/commands.json, log in logs/<node>_restart.log); wait for the run to finish,
    then stop the restarted node."""
    pids = wait_until_flying(out)
    time.sleep(2.0)
    os.killpg(pids[node], signal.SIGKILL)
    time.sleep(down_s)
    cmd = json.loads((out / "commands.json").read_text())[node]
    with open(out / "logs" / f"{node}_restart.log", "w") as log:
        again = subprocess.Popen(cmd, env=isolated_env(offset), stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True)
    try:
        finish(launcher, 180)
    finally:
        if again.poll() is None:
            os.killpg(again.pid, signal.SIGINT)
            again.wait(15)


@TIMING_SENSITIVE
def test_realtime_observer_killed_and_restarted_rejoins(tmp_path):
    """Realtime: the observer dies mid-run; the controller flies on with d_hat = 0 and says so; the
    observer is started again as the launcher started it, rejoins, and its estimates are used again
    to the end."""
    out = tmp_path / "restart"
    p = _launch(out, "--mode", "realtime", "--seed", "1", "--duration", "12", offset=62,
                record=False)
    _kill_and_restart(p, out, "observer", offset=62, down_s=1.0)
    m = json.loads((out / "metrics.json").read_text())
    ctrl = (out / "logs" / "controller.log").read_text()
    assert m["plant_end"]["state"] == "done" and not m["diverged"]
    silent, back = ctrl.rfind("observer silent"), ctrl.rfind("observer back")
    # degraded, then the restarted observer's estimates in use
    assert 0 <= silent < back, ctrl
    assert "observer up" in (out / "logs" / "observer_restart.log").read_text()
    assert m["plant_command_state"] == "fresh"
    # Without d_hat the backstepping drifts under seed 1's Delta x (metres); with the estimates
    # back the error shrinks again: at the end it is well below its worst.
    ts = np.load(out / "timeseries.npz")
    err = np.linalg.norm(ts["x"][:, 0:3] - ts["ref"][:, 0:3], axis=1)
    assert err[-1] < 0.75 * err.max(), (err[-1], err.max())
    assert_no_orphans(out)


@TIMING_SENSITIVE
def test_realtime_controller_killed_and_restarted_rejoins(tmp_path):
    """Realtime: the controller dies mid-slalom; the plant holds, then trims; the controller
    started again as the launcher started it rejoins the reference smoothly (trajectories.Rejoin)
    and flies the run to the end."""
    out = tmp_path / "restart_ctrl"
    # Without the compounded disturbance: under seed 1's Delta x the helicopter on trim is lost
    # about 2 s after its controller dies, about what a Python node takes to start again on a cold
    # machine; the rejoin under the disturbance is tested offline (tests/test_faults.py), where the
    # outage is exact.
    # 24 s: the restart's outage is the node's start-up plus discovery, 1-5 s here; the longer it
    # is, the farther the coasting vehicle and the longer its rejoin (trajectories.rejoin_width_s,
    # up to ~10 s).
    p = _launch(out, "--mode", "realtime", "--seed", "1", "--duration", "24", "--no-disturbance",
                offset=63, record=False)
    plant_log = out / "logs" / "plant.log"
    _kill_and_restart(p, out, "controller", offset=63, down_s=0.0)
    m = json.loads((out / "metrics.json").read_text())
    log = plant_log.read_text()
    assert m["plant_end"]["state"] == "done", log
    assert "command stale" in log and "holding trim" in log
    # the restarted controller's commands fly the vehicle
    assert log.count("commands arriving") >= 2, log
    assert "rejoining" in (out / "logs" / "controller_restart.log").read_text()
    assert m["plant_command_state"] == "fresh"
    # The outage is the restart's start-up plus discovery, 1-5 s on this machine; the vehicle
    # coasts on trim meanwhile. Back on the slalom by the end when it was short (offline: 2 cm);
    # after a long one the coasting vehicle may be tens of metres off and the rejoin is not
    # expected to finish in the run.
    stamps = [float(re.search(r"\[(\d+\.\d+)\]", line).group(1)) for line in log.splitlines()
              if "command stale" in line or "commands arriving" in line]
    # arriving, stale (the kill), arriving again (the restarted controller)
    outage = stamps[2] - stamps[1]
    if outage <= 2.5:
        assert m["final_pos_error_m"] < 0.3, (outage, m["final_pos_error_m"])
    else:
        warnings.warn(f"restart outage {outage:.1f} s: final error "
                      f"{m['final_pos_error_m']:.2f} m not checked")
    assert_no_orphans(out)


BAD_FILES = {
    "syntax": ("/**:\n  ros__parameters:\n    dobc: [\n", "invalid parameter file"),
    "unknown_key": ("/**:\n  ros__parameters:\n    faults:\n"
                    "      odometry_nosie_std: [0.1, 0.1, 0.1, 0.1]\n",
                    "'faults.odometry_nosie_std'"),
    "wrong_type": ("/**:\n  ros__parameters:\n    timing:\n      duration_s: fast\n",
                   "timing.duration_s"),
    "bad_value": ("/**:\n  ros__parameters:\n    faults:\n      odometry_drop_rate: 2.0\n",
                  "faults.odometry_drop_rate"),
}


@pytest.mark.parametrize("exe", [("heli_sim", "plant"), ("heli_control", "observer"),
                                 ("heli_control", "trajectory"), ("heli_control", "controller"),
                                 ("heli_control", "monitor")])
def test_bad_parameter_file_stops_each_node_naming_file_key_and_reason(tmp_path, exe):
    from heli_control.graph.processes import node_command
    for name, (text, needle) in BAD_FILES.items():
        f = tmp_path / f"{name}.yaml"
        f.write_text(text)
        extra = ["-p", f"output_dir:={tmp_path}"] if exe[1] == "monitor" else []
        r = subprocess.run([*node_command(*exe), "--ros-args", "--params-file", str(f), *extra],
                           env=isolated_env(70), capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (name, r.stdout, r.stderr)
        assert needle in r.stderr and str(f.name) in r.stderr, (name, r.stderr)
