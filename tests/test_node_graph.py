"""Integration tests: the real nodes as separate processes over DDS (no mocks of rclpy).

Each test runs graphs on loopback only (the Fast DDS profile of scripts/_env.sh,
see tests/ros_env.py) in a ROS_DOMAIN_ID of its own, derived from the pytest session's.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from graph_run import (
    assert_no_orphans,
    finish,
    wait_for_realtime_plant_time,
    wait_until_flying,
)
import numpy as np
import pytest
from ros_env import isolated_env

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_msgs_py.params.timing import TimingConfig

pytestmark = pytest.mark.ros  # node processes over DDS

REPO = Path(__file__).resolve().parents[1]


def _exe(pkg: str, name: str) -> list[str]:
    """The installed executable, where the launcher finds it (.venv/bin, or lib/<pkg>/ as colcon
    lays it out)."""
    from heli_control.graph.processes import node_command
    return node_command(pkg, name)


def _env(offset: int) -> dict:
    return isolated_env(offset)


def _launch(out: Path, *args: str, offset: int = 0) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--out", str(out), *args]
    if "--no-record" not in args and _launcher_supports("--no-record"):
        cmd.append("--no-record")
    return subprocess.Popen(cmd, env=_env(offset), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _launcher_supports(flag: str) -> bool:
    from heli_control.tools import launch_sil as launcher
    return any(flag in a.option_strings for a in launcher.build_parser()._actions)


#: Realtime tests that kill a node: a hover at 100 Hz without the visualization, the node killed
#: once the start blend (reference.start_blend_s, 4 s) is over, so the outcome does not depend on
#: how busy the machine is (see tests/test_fault_injection.py's REALTIME_LIGHT).
REALTIME_HOVER = ("--mode", "realtime", "--scenario", "hover", "--control-rate-hz", "100",
                  "--no-visualization", "--seed", "1")
SETTLED_S = 6.0


def _kill_once_flying(p: subprocess.Popen, out: Path, node: str, after_s: float) -> None:
    """SIGKILL ``node``'s process group once the plant has flown ``after_s`` on commands (it
    first waits for discovery)."""
    pids = wait_until_flying(out, proc=p)
    wait_for_realtime_plant_time(out, after_s, proc=p)
    os.killpg(pids[node], signal.SIGKILL)


def _offline(seed: int, duration: float) -> tuple[dict, np.ndarray]:
    from heli_control.sim.run_files import run_metrics
    res = simulate(RunConfig.from_files(seed=seed, duration_s=duration))
    return run_metrics(res), res.x


#: Lockstep runs that must equal the offline loop: name -> (run options, duration, end).
EQUAL_RUNS = {
    "dobc-slalom": ({}, 6.0, "completed"),
    "bsmc-slalom": ({"controller": "bsmc"}, 4.0, "completed"),
    # the equations as printed tip over within 1.5 s (docs/paper-study.md): equal to the end
    "paper-variant": ({"variant": "paper"}, 3.0, "diverged"),
    "dobc-circle": ({"scenario": "circle"}, 4.0, "completed"),
    "dobc-explicit": ({"discretization": "explicit"}, 4.0, "completed"),
}


@pytest.mark.parametrize("name", list(EQUAL_RUNS))
def test_lockstep_equals_offline(tmp_path, name):
    options, duration, end = EQUAL_RUNS[name]
    from heli_control.api import run
    out = tmp_path / "ls"
    flags = [a for k, v in options.items() for a in (f"--{k}", v)]
    text = finish(_launch(out, "--mode", "lockstep", "--seed", "1", "--duration",
                          f"{duration:g}", *flags, offset=11), 240)
    m = json.loads((out / "metrics.json").read_text())
    ts = np.load(out / "timeseries.npz")
    off = run(seed=1, duration_s=duration, **options)
    assert m["end_reason"].startswith(end), text
    assert m["end_reason"] == off.metrics["end_reason"]
    assert ts["x"].shape == off.result.x.shape
    # The monitor records the state as decoded from Odometry (ENU/FLU on the wire);
    # the offline loop records the plant's own state: equal up to the conversions' round-off.
    assert np.max(np.abs(ts["x"] - off.result.x)) < 1e-9
    # the controller flies on the decoded state in both: the same commands, bit for bit
    assert np.array_equal(ts["u"], off.result.u)
    for key in ("rms_pos_error_m", "max_pos_error_m", "t_end_s"):
        want = off.metrics[key]   # None where the run is shorter than the metrics' window
        assert (m[key] is None) if want is None else m[key] == pytest.approx(want, abs=1e-9), key
    for c in ("col", "lon", "lat", "ped"):
        assert m["control_total_variation"][c] == off.metrics["control_total_variation"][c]
    if name == "dobc-slalom":
        assert m["rms_pos_error_m"] < 0.0025  # and it tracks the slalom: measured 0.81 mm
    assert_no_orphans(out)


def test_lockstep_deterministic_with_other_core_busy(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    finish(_launch(a, "--mode", "lockstep", "--seed", "3", "--duration", "2", offset=12), 180)
    busy = subprocess.Popen([sys.executable, "-c",
                             "import time\nt=time.time()\nwhile time.time()-t<120: pass"])
    try:
        finish(_launch(b, "--mode", "lockstep", "--seed", "3", "--duration", "2", offset=12), 240)
    finally:
        busy.kill()
    xa, xb = np.load(a / "timeseries.npz")["x"], np.load(b / "timeseries.npz")["x"]
    ua, ub = np.load(a / "timeseries.npz")["u"], np.load(b / "timeseries.npz")["u"]
    assert xa.shape == xb.shape == (2001, 12)
    assert np.array_equal(xa, xb) and np.array_equal(ua, ub)


def test_two_namespaced_vehicles_do_not_cross_talk(tmp_path):
    one, two = tmp_path / "heli1", tmp_path / "heli2"
    p1 = _launch(one, "--mode", "lockstep", "--seed", "1", "--duration", "2",
                 "--namespace", "/heli1", offset=13)
    p2 = _launch(two, "--mode", "lockstep", "--seed", "2", "--duration", "2",
                 "--namespace", "/heli2", offset=13)
    finish(p1, 300)
    finish(p2, 300)
    for out, seed in ((one, 1), (two, 2)):
        ts = np.load(out / "timeseries.npz")
        _, x_off = _offline(seed, 2.0)
        assert ts["x"].shape == x_off.shape
        assert np.max(np.abs(ts["x"] - x_off)) < 1e-9, (
            f"vehicle {out.name} saw the other vehicle's traffic")
    # The two seeds give different flights: had the graphs mixed, one would match the other.
    assert not np.allclose(np.load(one / "timeseries.npz")["x"],
                           np.load(two / "timeseries.npz")["x"])


def test_realtime_killed_controller_leaves_plant_flying_on_stale_command(tmp_path):
    out = tmp_path / "rt"
    p = _launch(out, *REALTIME_HOVER, "--no-disturbance", "--duration", "12", offset=14)
    _kill_once_flying(p, out, "controller", SETTLED_S)
    text = finish(p, 120)
    m = json.loads((out / "metrics.json").read_text())
    # On trim in a settled hover the vehicle stays (offline: 1.5 m in 20 s): the run completes.
    assert m["plant_end"]["state"] == "done", text
    assert m["stale_ticks"] > 0                      # the plant noticed and held the last command
    # then fell back to trim after timing.fallback_after_s
    assert m["plant_command_state"] == "trim"
    log = (out / "logs" / "plant.log").read_text()
    assert "command stale" in log and "holding trim" in log
    assert m["samples_published"] > m["samples_recorded"]  # odometry went on without commands
    assert_no_orphans(out)


def test_invalid_parameters_refused(tmp_path):
    env = _env(15)
    # At start: the node exits with a message naming the parameter.
    r = subprocess.run([*_exe("heli_control", "controller"), "--ros-args", "-p", "dobc.k_z:=-1.0"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "dobc.k_z" in r.stderr and ("> 0" in r.stderr or "out of range" in r.stderr)
    r = subprocess.run([*_exe("heli_sim", "plant"), "--ros-args",
                        "-p", "helicopter.inertia_kg_m2:=[0.1, 0.2]"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "helicopter.inertia_kg_m2" in r.stderr
    # At run time: set_parameters is refused with the reason, a valid change accepted.
    node = subprocess.Popen(_exe("heli_control", "controller"), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        results = _set_parameters(env, "/controller", [("dobc.k_z", -1.0), ("dobc.k_z", 2.0),
                                                       ("timing.mode", "realtime")])
    finally:
        os.killpg(node.pid, signal.SIGINT)
        node.wait(10)
    (bad_ok, bad_reason), (good_ok, _), (ro_ok, _) = results
    assert not bad_ok and "dobc.k_z" in bad_reason
    assert good_ok
    assert not ro_ok  # structure is read-only for a run


def _set_parameters(env: dict, node_name: str, changes) -> list[tuple[bool, str]]:
    code = f"""
import json, rclpy, sys
from rclpy.parameter import Parameter
from rcl_interfaces.srv import SetParameters
rclpy.init()
n = rclpy.create_node('param_probe')
cli = n.create_client(SetParameters, '{node_name}/set_parameters')
if not cli.wait_for_service(timeout_sec=30):
    print(json.dumps('no service')); sys.exit(1)
out = []
for name, value in {changes!r}:
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    fut = cli.call_async(req)
    rclpy.spin_until_future_complete(n, fut, timeout_sec=30)
    r = fut.result().results[0]
    out.append([r.successful, r.reason])
print(json.dumps(out))
n.destroy_node(); rclpy.shutdown()
"""
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=90)
    assert r.returncode == 0, r.stdout + r.stderr
    return [tuple(x) for x in json.loads(r.stdout.strip().splitlines()[-1])]


#: Stop requests as a terminal or a supervisor sends them: the signals, 20 ms apart.
STOP_VARIANTS = {"SIGINT": (signal.SIGINT,), "SIGINTx2": (signal.SIGINT, signal.SIGINT),
                 "SIGTERM": (signal.SIGTERM,)}


@pytest.mark.parametrize("variant", list(STOP_VARIANTS))
def test_ctrl_c_stops_every_process(tmp_path, variant):
    """Lockstep, flying: the launcher gets the signal(s) (a terminal's Ctrl-C reaches its
    foreground group), stops every node, exits 130, and the monitor keeps what was flown."""
    out = tmp_path / "int"
    p = _launch(out, "--mode", "lockstep", "--seed", "0", "--duration", "25", offset=16)
    wait_until_flying(out, proc=p)
    for i, sig in enumerate(STOP_VARIANTS[variant]):
        if i:
            time.sleep(0.02)
        os.killpg(p.pid, sig)
    try:
        text, _ = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        pytest.fail("launcher did not stop on SIGINT")
    # the launcher's documented status for an interrupted run; every node stopped cleanly
    assert p.returncode == 130, text
    exits = json.loads((out / "exit_codes.json").read_text())
    assert set(exits.values()) == {0}, exits
    # The monitor kept what was flown: the series up to its last complete sample, the same as
    # the offline loop's first samples (up to the wire's round-off), and where it stopped.
    m = json.loads((out / "metrics.json").read_text())
    ts = np.load(out / "timeseries.npz")
    n = ts["t"].size
    assert m["end_reason"] == f"interrupted at t = {ts['t'][-1]:.3f} s", (m["end_reason"], text)
    assert 1 <= n < 25001 and m["samples_recorded"] == n
    _, x_off = _offline(0, 25.0)
    assert np.max(np.abs(ts["x"] - x_off[:n])) < 1e-9
    assert_no_orphans(out)


def test_a_node_that_does_not_stop_is_killed_after_the_grace_periods(tmp_path):
    """The observer is frozen (SIGSTOP) when the launcher is interrupted: it gets SIGINT, SIGTERM
    5 s later and SIGKILL 2 s after that (docs/integration.md); every other node stops on the
    first, and nothing is left."""
    out = tmp_path / "frozen"
    p = _launch(out, "--mode", "lockstep", "--seed", "0", "--duration", "25", "--no-analysis",
                offset=18)
    pids = wait_until_flying(out, proc=p)
    os.killpg(pids["observer"], signal.SIGSTOP)
    t0 = time.monotonic()
    os.killpg(p.pid, signal.SIGINT)
    try:
        text, _ = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    took = time.monotonic() - t0
    assert p.returncode == 130, text
    exits = json.loads((out / "exit_codes.json").read_text())
    assert exits.pop("observer") == -signal.SIGKILL, (exits, text)
    assert set(exits.values()) == {0}, exits
    # the 5 s and 2 s of grace, and the others' own stop (measured 7.4 s in all)
    assert 7.0 <= took < 10.0, took
    assert_no_orphans(out)


def test_realtime_silent_observer_degrades_to_backstepping(tmp_path):
    out = tmp_path / "rt_obs"
    p = _launch(out, *REALTIME_HOVER, "--duration", "14", offset=17)
    _kill_once_flying(p, out, "observer", SETTLED_S)
    text = finish(p, 120)
    m = json.loads((out / "metrics.json").read_text())
    log = (out / "logs" / "controller.log").read_text()
    assert "observer silent" in log, log
    assert m["plant_end"]["state"] == "done", text       # the run went on to the end
    assert m["plant_command_state"] == "fresh"            # the controller answered to the end
    # Without d̂ the backstepping alone is held off by this seed's large Δx: offline, the hover
    # error grows from 5 cm to 0.99 m in the 8 s without the observer, and the vehicle flies.
    assert not m["diverged"]
    assert 0.3 < m["final_pos_error_m"] < 3.0, m["final_pos_error_m"]
    assert_no_orphans(out)


def test_lockstep_with_a_silent_controller_stops_after_the_timeout_naming_it(tmp_path):
    """The controller stops answering mid-run (SIGSTOP: alive, matched, silent): the plant gives
    up after timing.lockstep_timeout_s with a message naming the topic and the controller, the
    run ends with exit code 3 (the plant's and the monitor's), and no process is left (the
    stopped controller included)."""
    out = tmp_path / "silent"
    # timing.yaml's timeout (it is also how long the plant waits for its peers at start, so a
    # shorter one would end a slow start-up first)
    timeout = TimingConfig.lockstep_timeout_s
    p = _launch(out, "--mode", "lockstep", "--duration", "25", "--no-analysis", offset=19)
    pids = wait_until_flying(out, proc=p)   # past t = 0: complete samples exist
    silenced_at = time.time()
    os.killpg(pids["controller"], signal.SIGSTOP)
    try:
        text, _ = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 3, text
    log = (out / "logs" / "plant.log").read_text()
    line = next(ln for ln in log.splitlines() if "lockstep: no command for t=" in ln)
    assert "'/command/actuators' within" in line and "the controller is silent" in line, line
    # given up one timeout after the controller fell silent (+ the 0.1 s watchdog and a loaded
    # machine's delay; - the step in flight)
    gave_up = float(line.split("[")[2].split("]")[0])
    assert timeout - 0.1 <= gave_up - silenced_at < timeout + 3.0, gave_up - silenced_at
    exits = json.loads((out / "exit_codes.json").read_text())
    assert exits["plant"] == 3 and exits["monitor"] == 3, exits
    assert_no_orphans(out)


_INTAKE_PROBE = """
import json, sys, time
import numpy as np, rclpy
from sensor_msgs.msg import JointState
from heli_msgs_py.runtime.node_runtime import make_executor
from heli_msgs_py.runtime.taking import take_waiting
from heli_msgs_py.wire import codecs, topics
from heli_sim.nodes.plant import PlantNode
rclpy.init(args=['--ros-args', '-p', 'timing.mode:=' + sys.argv[1],
                 '-p', 'timing.wait_for_monitor:=true'])
plant = PlantNode()
served = set(plant.subscriptions)
other = rclpy.create_node('command_source')
pub = other.create_publisher(JointState, topics.COMMAND, topics.data_qos(sys.argv[1]))
executor = make_executor()
executor.add_node(plant)
deadline = time.monotonic() + 30
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    executor.spin_once(timeout_sec=0.05)
pub.publish(codecs.encode_command_cdr(np.array([0.1, 0.2, 0.3, 0.4]), 0))
end = time.monotonic() + 1.0
while time.monotonic() < end:   # the executor runs whatever it serves
    executor.spin_once(timeout_sec=0.05)
left = [codecs.decode_command(m)[1].tolist() for m, _ in take_waiting(plant.sub_command)]
print(json.dumps({"served": plant.sub_command in served,
                  "served_topics": sorted(s.topic_name for s in served), "left_in_queue": left}))
"""


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_the_realtime_plant_executor_leaves_the_commands_to_the_loop(mode):
    """Realtime: the executor (the stack's EventsExecutor) does not serve command/actuators, so a
    command published to the plant waits in the queue for the integration loop; lockstep: the
    executor serves it (the plant decodes it in its callback). The other subscriptions are served
    in both."""
    r = subprocess.run([sys.executable, "-c", _INTAKE_PROBE, mode], env=_env(45),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert {"/monitor/status", "/run/progress"} <= set(got["served_topics"])
    if mode == "realtime":
        assert not got["served"] and got["left_in_queue"] == [[0.1, 0.2, 0.3, 0.4]]
    else:
        assert got["served"] and got["left_in_queue"] == []
