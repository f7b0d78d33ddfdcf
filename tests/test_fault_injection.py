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

from graph_run import (
    assert_no_orphans,
    finish,
    realtime_plant_time_s,
    rosbags_messages,
    wait_for_realtime_plant_time,
    wait_until_flying,
)
import numpy as np
import pytest
from ros_env import isolated_env
import yaml

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import FAULTS
from heli_sim.physics.faults import FaultConfig

pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]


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


#: The faults neither controller survives (docs/faults.md): flown as documented (seed 1, the 25 s
#: slalom, the fault as catalogued) to their end, at 200 Hz as the other faults here.
DIVERGING = ("lateral_cyclic_stuck", "collective_saturated", "servo_runaway")


@pytest.mark.parametrize("fault", [f for f in FAULTS if f != "none"])
def test_each_fault_over_dds(tmp_path, fault):
    """Each catalogue fault in a lockstep run over DDS ends as documented, with the offline
    loop's end exactly (lockstep is deterministic): the two diverging faults as docs/faults.md
    says, the others flown through (3 s, onsets moved into the run); 200 Hz."""
    out = tmp_path / fault
    offset = 42 + list(FAULTS).index(fault)
    faults, duration = ((dict(FAULTS[fault][0]), 25.0) if fault in DIVERGING
                        else (_short(fault), 3.0))
    text = finish(_launch(out, "--seed", "1", "--duration", f"{duration:g}", "--control-rate-hz",
                          "200", offset=offset, faults=faults), 300)
    m = json.loads((out / "metrics.json").read_text())
    fault_config = FaultConfig.from_parameters({f"faults.{k}": v for k, v in faults.items()})
    off = simulate(RunConfig.from_files(seed=1, duration_s=duration, faults=fault_config,
                                        control_rate_hz=200.0))
    assert m["end_reason"] == off.end_reason, (m["end_reason"], off.end_reason, text)
    # the same flight: states up to the wire's round-off, commands to the bit
    ts = np.load(out / "timeseries.npz")
    assert ts["x"].shape == off.x.shape
    error = ts["x"] - off.x
    # the monitor's Euler angles come from the wire's quaternion, in (-pi, pi]; the plant's own
    # yaw is continuous (a vehicle spinning on its stuck cyclic passes pi)
    error[:, 6:9] = np.angle(np.exp(1j * error[:, 6:9]))
    assert np.max(np.abs(error)) < 1e-9
    assert np.array_equal(ts["u"], off.u)
    if fault in DIVERGING:
        # docs/faults.md at 1 kHz: the DOBC diverges at 17.84 s (stuck), 20.17 s (saturated),
        # 0.22 s (runaway servo)
        assert m["end_reason"].startswith("diverged: "), m["end_reason"]
        assert m["plant_end"]["state"] in ("done", "lost"), text
    else:
        assert m["plant_end"]["state"] == "done", text
        assert m["end_reason"] == "completed", m["end_reason"]
    assert m["plant_end"]["faults"] == fault_config.active()
    msgs = _read_bag(out / "bag")
    _assert_bag_finite(msgs)
    diag = _diagnostics(msgs, "/plant")
    # The nodes' clocks are the host's by default (no use_sim_time): diagnostics on wall time.
    assert all(a.header.stamp.sec > 1e9 for a in msgs["/diagnostics"])
    # the fault is in the bag
    assert json.loads(diag["faults"]) == fault_config.active()
    if fault == "gust_1_cos":   # the analysis of the bag alone shows the fault
        from heli_control.recording import analysis
        report = analysis.analyze([out / "bag"], out / "analysis")
        text = (out / "analysis" / "report.md").read_text()
        assert "## Faults injected" in text and "| gust | one_minus_cos" in text, text[:2000]
        assert report.runs[0].metrics["faults"]["active"] == m["plant_end"]["faults"]
    if fault_config.affects_measurement:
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
    # lockstep flies the offline loop's run: the roll passes 85 deg at t = 0.610 s (measured)
    assert m["diverged"] and m["end_reason"].startswith("diverged: |roll| = "), text
    assert m["t_end_s"] == pytest.approx(0.61, abs=0.01)
    msgs = _read_bag(out / "bag")
    _assert_bag_finite(msgs)
    assert_no_orphans(out)


#: The realtime tests below start one more process (a rogue publisher, a restarted node) while
#: the stack flies. At 200 Hz with the visualization the stack takes about 1.8 of the machine's
#: 2 cores (measured per process from /proc) and a node then takes 3-10 s to start; at 100 Hz
#: without the visualization it takes about 1.25 and leaves room for the newcomer. The vehicle
#: hovers: on the slalom a late timer tick or a coasting outage costs metres, in a hover after the
#: start blend (reference.start_blend_s, 4 s) it costs centimetres (offline: 20 s on trim drift
#: 1.5 m and the restarted controller rejoins to 3 cm), so what is tested does not depend on how
#: busy the machine is.
REALTIME_LIGHT = ("--mode", "realtime", "--scenario", "hover", "--control-rate-hz", "100",
                  "--no-visualization")
#: Plant time by which the hover has settled after the start blend (s).
SETTLED_S = 6.0

ROGUE = r"""
import math, sys, time, rclpy
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from heli_msgs_py.wire import topics

rclpy.init()
n = rclpy.create_node('rogue')
po = n.create_publisher(Odometry, topics.ODOMETRY, topics.REALTIME_QOS)
pc = n.create_publisher(JointState, topics.COMMAND, topics.REALTIME_QOS)
# Publish only once the stack's subscriptions are matched (controller, observer, monitor on
# odometry; plant and observer on the command), however slow discovery is.
deadline = time.monotonic() + 60.0
while po.get_subscription_count() < 3 or pc.get_subscription_count() < 2:
    if time.monotonic() > deadline:
        sys.exit("rogue: the stack's subscriptions were not matched within 60 s")
    rclpy.spin_once(n, timeout_sec=0.05)
t_end = time.monotonic() + float(sys.argv[1])
names = ['delta_col', 'delta_lon', 'delta_lat', 'delta_ped']
while time.monotonic() < t_end:
    o = Odometry()
    o.header.frame_id = 'odom'
    o.pose.pose.position.x = math.nan
    o.pose.pose.orientation.w = 1.0
    pc.publish(JointState(name=names, position=[math.nan, 0.0, 0.0, 0.0]))
    pc.publish(JointState(name=names, position=[5.0, 0.0, 0.0, 0.0]))
    pc.publish(JointState(name=['a', 'b'], position=[0.0, 0.0]))
    # a valid command stamped a day ahead of the plant's time
    future = JointState(name=names, position=[0.0, 0.0, 0.0, 0.0])
    future.header.stamp.sec = 86400
    pc.publish(future)
    po.publish(o)
    # a finite odometry stamped t = 0, long accepted: from the past
    past = Odometry()
    past.header.frame_id, past.child_frame_id = 'odom', 'base_link'
    past.pose.pose.orientation.w = 1.0
    po.publish(past)
    rclpy.spin_once(n, timeout_sec=0.05)
n.destroy_node(); rclpy.shutdown()
"""


def test_malformed_messages_rejected_counted_and_the_run_goes_on(tmp_path):
    """A rogue node publishes NaN odometry, odometry stamped in the past, NaN and out-of-range
    commands, commands with the wrong joint names and commands stamped in the future into a
    realtime run: each is rejected and counted on /diagnostics by the node it reaches, and the
    good commands fly the vehicle to the end."""
    out = tmp_path / "rogue"
    # 30 s: the rogue is one more Python process starting on a busy machine (seconds); it
    # publishes for 5 s once matched, well inside the run.
    p = _launch(out, *REALTIME_LIGHT, "--seed", "1", "--duration", "30", "--no-disturbance",
                offset=61)
    wait_until_flying(out)
    rogue = subprocess.run([sys.executable, "-c", ROGUE, "5"], env=isolated_env(61),
                           capture_output=True, text=True, timeout=120)
    assert rogue.returncode == 0, rogue.stderr
    rogue_done_s = realtime_plant_time_s(out)
    finish(p, 180)
    m = json.loads((out / "metrics.json").read_text())
    assert rogue_done_s < m["t_end_s"], ("the rogue outlived the run", rogue_done_s)
    assert m["plant_end"]["state"] == "done" and not m["diverged"], m["end_reason"]
    msgs = _read_bag(out / "bag")
    plant = _diagnostics(msgs, "/plant")
    assert int(plant["rejected/command/actuators"]) > 0
    reasons = " ".join(k for k in plant if k.startswith("reason/"))
    assert "finite" in reasons and "out of range" in reasons and "names" in reasons, reasons
    assert "command/actuators: stamp from the future" in reasons, reasons
    for node in ("/controller", "/observer"):
        diag = _diagnostics(msgs, node)
        assert int(diag["rejected/odometry"]) > 0
        why = " ".join(k for k in diag if k.startswith("reason/"))
        assert "odometry: stamp from the past" in why and "finite" in why, (node, why)
    # The good commands (the controller's) kept the hover. Its steady error at 100 Hz is 5.2 cm
    # offline and about 12 cm in realtime (the plant flies each command from its arrival, a
    # millisecond or more into the period), 16 cm measured once with a suite running beside.
    assert m["final_pos_error_m"] < 0.25, m["final_pos_error_m"]
    assert_no_orphans(out)


def _kill_and_restart(launcher, out: Path, node: str, offset: int) -> float:
    """Once the plant has flown SETTLED_S, SIGKILL ``node`` and start it again at once exactly as
    the launcher did (DIR/commands.json, its scheduling: SCHED_FIFO where permitted, log in
    logs/<node>_restart.log); wait for the run to finish, then stop the restarted node. Returns
    the plant time of the kill (s).

    The scheduling matters: started with normal scheduling on a loaded machine, a restarted
    controller took 5.6 s to fly again (2.7 s otherwise), and the vehicle was lost on its first
    commands (computed with an observer that had not yet seen them)."""
    from heli_control.graph.processes import (
        DEFAULT_RT_PRIORITY,
        realtime_priority_allowed,
        scheduling,
    )
    pids = wait_until_flying(out, proc=launcher)
    killed_at = wait_for_realtime_plant_time(out, SETTLED_S, proc=launcher)
    os.killpg(pids[node], signal.SIGKILL)
    cmd = json.loads((out / "commands.json").read_text())[node]
    with open(out / "logs" / f"{node}_restart.log", "w") as log:
        again = subprocess.Popen(cmd, env=isolated_env(offset), stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True,
                                 preexec_fn=scheduling(node, "realtime", realtime_priority_allowed(
                                     DEFAULT_RT_PRIORITY)))
    try:
        finish(launcher, 180)
    finally:
        if again.poll() is None:
            os.killpg(again.pid, signal.SIGINT)
            again.wait(15)
    return killed_at


def _log_stamps(log: str, needle: str) -> list[float]:
    """The wall stamps (s) of the ROS log lines that contain ``needle``."""
    return [float(re.search(r"\[(\d+\.\d+)\]", line).group(1)) for line in log.splitlines()
            if needle in line]


def test_realtime_observer_killed_and_restarted_rejoins(tmp_path):
    """Realtime: the observer dies mid-run; the controller flies on with d_hat = 0 and says so; the
    observer is started again as the launcher started it, its estimates converge to the true
    disturbance again, and the controller uses them to the end."""
    out = tmp_path / "restart"
    # Seed 1's disturbance on: without d_hat the hover is held off by decimetres to metres
    # (offline: 0.7 m after a 6 s outage, 1.9 m after 15 s), and the estimates bring it back.
    p = _launch(out, *REALTIME_LIGHT, "--seed", "1", "--duration", "40", offset=62, record=False)
    _kill_and_restart(p, out, "observer", offset=62)
    m = json.loads((out / "metrics.json").read_text())
    ctrl = (out / "logs" / "controller.log").read_text()
    assert m["plant_end"]["state"] == "done" and not m["diverged"], m["end_reason"]
    silent, back = _log_stamps(ctrl, "observer silent"), _log_stamps(ctrl, "observer back")
    # degraded, then the restarted observer's estimates in use
    assert silent and back and silent[0] < back[-1], ctrl
    assert "observer up" in (out / "logs" / "observer_restart.log").read_text()
    assert m["plant_command_state"] == "fresh"
    ts = np.load(out / "timeseries.npz")
    end = ts["t"] > ts["t"][-1] - 3.0
    # The restarted observer's d_V in the last 3 s equals the plant's true d_V: measured RMS
    # error 0.034-0.055 m/s² against a disturbance of 0.86 m/s² (4-6 %). On a busy machine the
    # realtime observer misses a sample now and then (NaN in the record: 10 of 291 seen), so the
    # estimates it published are compared, and most of them must be there.
    d_hat, d_true = ts["d_hat"][end, 0:3], ts["d_true"][end, 0:3]
    published = np.all(np.isfinite(d_hat), axis=1)
    assert published.mean() > 0.8, published.mean()
    dv_err = np.sqrt(np.mean((d_hat[published] - d_true[published]) ** 2))
    dv_size = np.sqrt(np.mean(d_true ** 2))
    assert dv_err < 0.2 * dv_size, (dv_err, dv_size)
    # With the estimates back the hover error shrinks again: measured 6 cm at the end after
    # 56 cm (outage 3.3 s).
    err = np.linalg.norm(ts["x"][:, 0:3] - ts["ref"][:, 0:3], axis=1)
    assert err[-1] < 0.5 * err.max(), (err[-1], err.max(), back[-1] - silent[0])
    assert_no_orphans(out)


def test_realtime_controller_killed_and_restarted_rejoins(tmp_path):
    """Realtime: the controller dies in a hover; the plant holds, then trims; the controller
    started again as the launcher started it rejoins the reference smoothly (trajectories.Rejoin)
    and flies the run to the end."""
    out = tmp_path / "restart_ctrl"
    # Without the compounded disturbance: on trim under seed 1's Delta x the vehicle is lost in
    # seconds, and the restart's outage (a Python node's start-up plus discovery) is 1-10 s on a
    # busy machine; the rejoin under the disturbance after an exact outage is tested offline
    # (tests/test_faults.py).
    p = _launch(out, *REALTIME_LIGHT, "--seed", "1", "--duration", "30", "--no-disturbance",
                offset=63, record=False)
    _kill_and_restart(p, out, "controller", offset=63)
    m = json.loads((out / "metrics.json").read_text())
    log = (out / "logs" / "plant.log").read_text()
    assert m["plant_end"]["state"] == "done", log
    assert "command stale" in log and "holding trim" in log, log
    # arriving (the launcher's controller), stale (the kill), arriving again (the restart)
    arriving, stale = _log_stamps(log, "commands arriving"), _log_stamps(log, "command stale")
    assert len(arriving) >= 2 and arriving[0] < stale[0] < arriving[-1], log
    assert "rejoining" in (out / "logs" / "controller_restart.log").read_text()
    assert m["plant_command_state"] == "fresh"
    # Back on the hover at the end, whatever the outage was: measured 5.2 cm after 2.7 s on
    # trim, the hover's steady error at 100 Hz (offline, 200 Hz: 3 cm after up to 20 s).
    assert m["final_pos_error_m"] < 0.15, (m["final_pos_error_m"], arriving[-1] - stale[0])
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


#: The Foxglove bridge declares none of the run's parameters: its own, wrongly set.
BRIDGE_BAD_FILES = {
    **{k: BAD_FILES[k] for k in ("syntax", "unknown_key")},
    "wrong_type": ("/**:\n  ros__parameters:\n    port: fast\n", "parameter 'port'"),
    "bad_value": ("/**:\n  ros__parameters:\n    port: -3\n", "parameter 'port'"),
}
#: What each node needs besides the bad file to get as far as reading it.
#: (Not the bridge's port: a command-line value would win over the file's.)
NODE_EXTRA = {"monitor": ["-p", "output_dir:={tmp}"], "recorder": ["-p", "bag_path:={tmp}/bag"]}


@pytest.mark.parametrize("exe", [("heli_sim", "plant"), ("heli_control", "observer"),
                                 ("heli_control", "trajectory"), ("heli_control", "controller"),
                                 ("heli_control", "monitor"), ("heli_control", "recorder"),
                                 ("heli_control", "visualization"),
                                 ("heli_control", "foxglove_bridge")],
                         ids=lambda exe: exe[1])
def test_bad_parameter_file_stops_each_node_naming_file_key_and_reason(tmp_path, exe):
    from heli_control.graph.processes import node_command
    files = BRIDGE_BAD_FILES if exe[1] == "foxglove_bridge" else BAD_FILES
    for name, (text, needle) in files.items():
        f = tmp_path / f"{name}.yaml"
        f.write_text(text)
        extra = [a.format(tmp=tmp_path) for a in NODE_EXTRA.get(exe[1], [])]
        r = subprocess.run([*node_command(*exe), "--ros-args", "--params-file", str(f), *extra],
                           env=isolated_env(70), capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (name, r.stdout, r.stderr)
        assert needle in r.stderr and str(f.name) in r.stderr, (name, r.stderr)
