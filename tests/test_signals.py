"""Every executable stops cleanly on SIGINT, on SIGINT twice in quick succession (a terminal's
Ctrl-C plus the launch system's own) and on SIGTERM, both while it waits for its peers and while
the run flies: the exit status documented in docs/integration.md, no traceback, no FATAL log, no
abort, no process left, and the recorder's bag readable without repair."""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from graph_run import (
    assert_no_orphans,
    log_time,
    rosbags_messages,
    wait_for_realtime_plant_time,
    wait_until_flying,
)
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from ros_env import isolated_env

from heli_control.graph.processes import node_command
from heli_control.recording import bag_qos, bag_reader, bag_writer
from heli_msgs_py.wire import codecs, topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

#: How each variant is delivered: the signals, 20 ms apart.
VARIANTS = {"SIGINT": (signal.SIGINT,), "SIGINTx2": (signal.SIGINT, signal.SIGINT),
            "SIGTERM": (signal.SIGTERM,)}
#: Words that must never be in a stopping process's output.
UNCLEAN = ("Traceback", "FATAL", "Aborted", "terminate called", "KeyboardInterrupt")
#: Seconds after which a process still running after the signal has hung (fails the test).
EXIT_WITHIN_S = 20.0
#: A node's spin (s): it leaves its spin loop within one after a signal (docs/integration.md).
SPIN_S = 0.05
#: A node alone, waiting, exits (rclpy shut down, the interpreter gone) within this after the
#: signal: measured 0.17-0.22 s (also with the other core busy), three times over; the others
#: measured 0.57-0.68 s (the recorder, which finishes its bag), 0.32-0.43 s (the Foxglove
#: bridge, which stops its server) and 0.27-0.37 s (the player).
NODE_STOP_WITHIN_S = 0.7
STOP_WITHIN_S = {"recorder": 2.0, "foxglove_bridge": 1.3, "player": 1.1}

#: (package, executable) -> the line it prints once it is waiting for its peers or its data.
WAITING_MARKER = {
    ("heli_sim", "plant"): "plant up",
    ("heli_control", "observer"): "observer up",
    ("heli_control", "trajectory"): "trajectory up",
    ("heli_control", "controller"): "controller up",
    ("heli_control", "monitor"): "monitor up",
    ("heli_control", "visualization"): "visualization up",
    ("heli_control", "recorder"): "recording ",
    ("heli_control", "foxglove_bridge"): "foxglove_bridge up",
    ("heli_control", "player"): "waiting up to",
}
#: The exit status of a stop on request (docs/integration.md): 0 for the nodes; the player says
#: with 130 that the bag was not played to its end.
STOPPED_STATUS = {"player": 130}


class _Output:
    """A process's merged stdout/stderr, read in a thread (so a full pipe never blocks it)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc, self.text, self._lock = proc, "", threading.Lock()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._lock:
                self.text += line
        #: when the process closed its output (it has exited): monotonic s
        self.eof_at = time.monotonic()

    def wait_for(self, needle: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while needle not in self.text:
            assert self.proc.poll() is None, f"exited {self.proc.returncode}:\n{self.text}"
            assert time.monotonic() < deadline, f"no {needle!r} within {timeout} s:\n{self.text}"
            time.sleep(0.02)

    def finish(self, timeout: float) -> int:
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
            pytest.fail(f"still running {timeout} s after the signal:\n{self.text}")
        self._thread.join(5)
        return code


def _send(pgid: int, signals: tuple[int, ...]) -> tuple[float, float]:
    """Send ``signals`` 20 ms apart; when the first went (monotonic s, wall s)."""
    sent = time.monotonic(), time.time()
    for i, s in enumerate(signals):
        if i:
            time.sleep(0.02)
        os.killpg(pgid, s)
    return sent


def _long_bag(path: Path) -> Path:
    """A bag of two odometry samples 60 s apart: the player waits in between."""
    w = bag_writer.BagWriter(path)
    w.add_topic("/odometry", "nav_msgs/msg/Odometry",
                [bag_qos.qos_to_dict(topics.REALTIME_QOS)])
    for t_ns in (0, 60 * 10 ** 9):
        w.write("/odometry", serialize_message(codecs.encode_odometry(np.zeros(12), t_ns)),
                10 ** 18 + t_ns)
    w.close()
    return path


def _command(exe: tuple[str, str], tmp: Path, waiting: bool) -> list[str]:
    pkg, name = exe
    if name == "player":
        bag = _long_bag(tmp / "bag")
        return node_command(pkg, name) + ([str(bag), "--wait-for", "odometry"] if waiting
                                          else [str(bag)])
    cmd = node_command(pkg, name) + ["--ros-args"]
    if name == "monitor":
        cmd += ["-p", f"output_dir:={tmp / 'out'}"]
    if name == "recorder":
        cmd += ["-p", f"bag_path:={tmp / 'rec'}"]
    if name == "foxglove_bridge":
        cmd += ["-p", "port:=0"]
    return cmd


@pytest.mark.parametrize("exe", list(WAITING_MARKER), ids=[e[1] for e in WAITING_MARKER])
def test_each_executable_stops_cleanly_while_waiting(tmp_path, exe):
    """Alone (no peers, no data): started, then each signal variant once it says it waits."""
    runs = {}
    for i, variant in enumerate(VARIANTS):
        tmp = tmp_path / variant
        tmp.mkdir()
        proc = subprocess.Popen(_command(exe, tmp, waiting=True), env=isolated_env(90 + i),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        runs[variant] = _Output(proc)
    for variant, out in runs.items():
        out.wait_for(WAITING_MARKER[exe], 60)
    sent = {variant: _send(out.proc.pid, VARIANTS[variant]) for variant, out in runs.items()}
    for variant, out in runs.items():
        code = out.finish(EXIT_WITHIN_S)
        expected = STOPPED_STATUS.get(exe[1], 0)
        assert code == expected, (variant, code, out.text)
        assert not [w for w in UNCLEAN if w in out.text], (variant, out.text)
        said = {"player": "stopped on ", "foxglove_bridge": "foxglove_bridge stopped"}
        assert said.get(exe[1], "stopping on ") in out.text, (variant, out.text)
        # out of its spin loop within one spin (50 ms, docs/integration.md; 3x here), gone
        # within three times what its whole exit was measured to take
        took = out.eof_at - sent[variant][0]
        assert took < STOP_WITHIN_S.get(exe[1], NODE_STOP_WITHIN_S), (variant, took, out.text)
        if said.get(exe[1], "stopping on ") == "stopping on ":
            line = next(ln for ln in out.text.splitlines() if "stopping on " in ln)
            assert log_time(line) - sent[variant][1] < 3 * SPIN_S, (variant, line)
    if exe[1] == "player":
        assert all("before the end of the bag" in o.text for o in runs.values())
    if exe[1] == "recorder":  # a finished bag, not one left for repair
        for variant in VARIANTS:
            rec = tmp_path / variant / "rec"
            assert (rec / "metadata.yaml").is_file(), variant
            bag_reader.topics_of(rec)       # reads the MCAP summary: BagError if it is incomplete


def _importing_with_signals_caught(pid: int) -> bool:
    """Whether the process catches SIGTERM (its entry point's first act) while rclpy is not yet
    loaded (its C extension not mapped): the executable is still importing."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            caught = next(int(ln.split()[1], 16) for ln in fh if ln.startswith("SigCgt:"))
        with open(f"/proc/{pid}/maps") as fh:
            rclpy_loaded = "_rclpy_pybind11" in fh.read()
    except (OSError, StopIteration):
        return False
    return bool(caught & (1 << (signal.SIGTERM - 1))) and not rclpy_loaded


@pytest.mark.parametrize("exe", list(WAITING_MARKER), ids=[e[1] for e in WAITING_MARKER])
def test_each_executable_stops_cleanly_while_starting(tmp_path, exe):
    """Each signal variant while the executable is still importing (its entry point catches the
    signals first, rclpy is not loaded yet): the same clean stop as at any later moment."""
    for i, (variant, signals) in enumerate(VARIANTS.items()):
        tmp = tmp_path / variant
        tmp.mkdir()
        out = _Output(subprocess.Popen(_command(exe, tmp, waiting=True),
                                       env=isolated_env(25 + i), stdout=subprocess.PIPE,
                                       stderr=subprocess.STDOUT, text=True,
                                       start_new_session=True))
        deadline = time.monotonic() + 30
        while not _importing_with_signals_caught(out.proc.pid):
            assert out.proc.poll() is None and time.monotonic() < deadline, out.text
            time.sleep(0.001)
        _send(out.proc.pid, signals)
        code = out.finish(EXIT_WITHIN_S)
        assert code == STOPPED_STATUS.get(exe[1], 0), (variant, code, out.text)
        assert not [w for w in UNCLEAN if w in out.text], (variant, out.text)
        said = {"player": "stopped on ", "foxglove_bridge": "foxglove_bridge stopped"}
        assert said.get(exe[1], "stopping on ") in out.text, (variant, out.text)


def test_player_stops_cleanly_while_playing(tmp_path):
    """In the 60 s gap between two messages: stopped within the check interval, exit 130."""
    for i, (variant, signals) in enumerate(VARIANTS.items()):
        tmp = tmp_path / variant
        tmp.mkdir()
        out = _Output(subprocess.Popen(_command(("heli_control", "player"), tmp, waiting=False),
                                       env=isolated_env(93 + i), stdout=subprocess.PIPE,
                                       stderr=subprocess.STDOUT, text=True,
                                       start_new_session=True))
        out.wait_for("playing 1 topic", 60)
        _send(out.proc.pid, signals)
        t0 = time.monotonic()
        assert out.finish(EXIT_WITHIN_S) == 130, (variant, out.text)
        # the 50 ms check, plus rclpy's shutdown on a loaded machine
        assert time.monotonic() - t0 < 5.0, out.text
        assert not [w for w in UNCLEAN if w in out.text], (variant, out.text)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_the_flying_graph_stops_cleanly(tmp_path, variant):
    """A realtime run with recorder and visualization: once the plant flies, every node gets the
    signal(s) at once, as from a terminal's Ctrl-C. Each exits 0 without a traceback, and the
    bag is complete (read by rosbags, an independent reader) with what was flown."""
    out = tmp_path / "run"
    offset = 96 + list(VARIANTS).index(variant)
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--out", str(out),
           "--no-analysis", "--mode", "realtime", "--scenario", "hover", "--control-rate-hz",
           "100", "--visualization", "--duration", "60", "--no-disturbance"]
    launcher = _Output(subprocess.Popen(cmd, env=isolated_env(offset), stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True,
                                        start_new_session=True))
    pids = wait_until_flying(out, proc=launcher.proc)
    assert set(pids) >= {"plant", "observer", "trajectory", "controller", "monitor",
                         "visualization", "recorder"}, pids
    # flying for a second: the bag and the monitor have something in them
    wait_for_realtime_plant_time(out, 1.0, proc=launcher.proc)
    for name, pid in pids.items():
        _send(pid, VARIANTS[variant])
    # the launcher itself got no signal: it exits with the monitor's status, 0
    assert launcher.finish(120) == 0, launcher.text
    exits = json.loads((out / "exit_codes.json").read_text())
    assert exits == {name: 0 for name in pids}, (exits, launcher.text)
    # the monitor wrote what was flown, up to its last complete sample
    m = json.loads((out / "metrics.json").read_text())
    t = np.load(out / "timeseries.npz")["t"]
    assert m["end_reason"] == f"interrupted at t = {t[-1]:.3f} s", m["end_reason"]
    assert 0.5 <= t[-1] < 60.0 and m["samples_recorded"] == t.size
    for name in pids:
        log = (out / "logs" / f"{name}.log").read_text()
        assert not [w for w in UNCLEAN if w in log], (name, log)
        assert "stopping on " in log, (name, log)
    msgs = rosbags_messages(out / "bag")
    n_odometry = sum(1 for topic, _, _ in msgs if topic == "/odometry")
    assert n_odometry > 100, n_odometry     # > 1 s at 100 Hz
    assert_no_orphans(out)
