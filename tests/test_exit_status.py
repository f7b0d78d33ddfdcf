"""Every row of the exit-status table (heli_msgs_py.runtime.exit_status, docs/integration.md) is
run by a test: the rows no other test runs are run here, the others name the test that does."""

from __future__ import annotations

import ast
import json
from pathlib import Path
import resource
import signal
import subprocess
import sys
import time

from graph_run import assert_no_orphans
import pytest
from ros_env import isolated_env
import yaml

from heli_control.graph.processes import node_command
from heli_msgs_py.runtime import exit_status
from heli_msgs_py.runtime.exit_status import (
    BAD_ARGUMENTS,
    FAILED,
    INTERRUPTED,
    LOCKSTEP_TIMEOUT,
    NOTHING_RECORDED,
    OK,
    WALL_TIMEOUT,
)

TESTS = Path(__file__).resolve().parent
LAUNCHER = "launch_sil, scripts/run_sil.sh"
NODES = ("plant", "observer", "trajectory", "controller", "monitor", "visualization",
         "recorder", "foxglove_bridge")
#: Rows run by a test of another file: (executable, status) -> "file.py::test".
ELSEWHERE = {
    **{(n, OK): "test_signals.py::test_each_executable_stops_cleanly_while_waiting"
       for n in NODES},
    **{(n, BAD_ARGUMENTS): "test_fault_injection.py::"
       "test_bad_parameter_file_stops_each_node_naming_file_key_and_reason" for n in NODES},
    ("plant", LOCKSTEP_TIMEOUT): "test_node_graph.py::"
    "test_lockstep_with_a_silent_controller_stops_after_the_timeout_naming_it",
    ("monitor", LOCKSTEP_TIMEOUT): "test_node_graph.py::"
    "test_lockstep_with_a_silent_controller_stops_after_the_timeout_naming_it",
    ("player", OK): "test_bag_run.py::test_replay_into_a_fresh_observer_reproduces_the_estimates",
    ("player", FAILED): "test_bag_run.py::test_a_pace_the_player_cannot_keep_is_one_error_line",
    ("player", BAD_ARGUMENTS):
        "test_bag_run.py::test_a_pace_the_player_cannot_keep_is_one_error_line",
    ("player", INTERRUPTED): "test_signals.py::test_player_stops_cleanly_while_playing",
    (LAUNCHER, OK): "test_node_graph.py::test_lockstep_equals_offline",
    (LAUNCHER, FAILED): "test_bag_crash.py::test_sigkill_mid_run_then_repair",
    (LAUNCHER, BAD_ARGUMENTS):
        "test_bag_crash.py::test_unwritable_bag_path_stops_the_run_at_start",
    (LAUNCHER, LOCKSTEP_TIMEOUT): "test_node_graph.py::"
    "test_lockstep_with_a_silent_controller_stops_after_the_timeout_naming_it",
    (LAUNCHER, INTERRUPTED): "test_node_graph.py::test_ctrl_c_stops_every_process",
}
#: Rows run here: (executable, status) -> test of this file.
HERE = {
    ("plant", FAILED): "test_plant_whose_realtime_loop_fails_exits_1",
    ("monitor", NOTHING_RECORDED): "test_a_run_without_a_complete_sample_exits_4",
    (LAUNCHER, NOTHING_RECORDED): "test_a_run_without_a_complete_sample_exits_4",
    ("recorder", FAILED): "test_recorder_that_cannot_finish_its_bag_exits_1",
    (LAUNCHER, WALL_TIMEOUT): "test_launcher_past_its_timeout_exits_124_and_stops_every_node",
}


def _test_functions(path: Path) -> set[str]:
    return {n.name for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")}


def test_every_row_of_the_table_is_run_by_a_test():
    rows = {(exe, code) for exe, code, _ in exit_status.rows()}
    assert rows == ELSEWHERE.keys() | HERE.keys(), rows ^ (ELSEWHERE.keys() | HERE.keys())
    assert not ELSEWHERE.keys() & HERE.keys()
    for row, ref in ELSEWHERE.items():
        file, test = ref.split("::")
        assert test in _test_functions(TESTS / file), (row, ref)
    mine = _test_functions(Path(__file__))
    assert set(HERE.values()) <= mine, set(HERE.values()) - mine


_FAILING_LOOP = """
import sys
from heli_sim.nodes import plant, realtime_stepper, start_gate
start_gate.StartGate.missing = lambda self: None          # no peers needed to start
def failing(self, now):
    raise RuntimeError("injected loop failure")
realtime_stepper.RealtimeStepper._tick = failing
sys.exit(plant.main(["plant", "--ros-args", "-p", "timing.mode:=realtime",
                     "-p", "timing.wait_for_monitor:=false"]))
"""


@pytest.mark.ros
def test_plant_whose_realtime_loop_fails_exits_1():
    """A failure inside the realtime integration loop ends the run: said, exit status 1."""
    r = subprocess.run([sys.executable, "-c", _FAILING_LOOP], env=isolated_env(20),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == FAILED, r.stdout + r.stderr
    assert "realtime loop failed: RuntimeError('injected loop failure')" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.ros
def test_a_run_without_a_complete_sample_exits_4(tmp_path):
    """The lockstep plant gives up at start (a timeout shorter than discovery): the monitor has
    no sample, writes nothing and exits 4; the launcher passes its status on."""
    params = tmp_path / "impatient.yaml"
    params.write_text(yaml.safe_dump(
        {"/**": {"ros__parameters": {"timing": {"lockstep_timeout_s": 0.01}}}}))
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "heli_control.tools.launch_sil", "--mode",
                        "lockstep", "--duration", "2", "--no-record", "--no-analysis",
                        "--params-file", str(params), "--out", str(out)],
                       env=isolated_env(21), capture_output=True, text=True, timeout=120)
    exits = json.loads((out / "exit_codes.json").read_text())
    assert exits["monitor"] == NOTHING_RECORDED, exits
    assert r.returncode == NOTHING_RECORDED, r.stderr
    assert "waited 0.01 s at start" in (out / "logs" / "plant.log").read_text()
    assert "no complete sample" in (out / "logs" / "monitor.log").read_text()
    assert not (out / "metrics.json").exists()


def _recorder(bag: Path, offset: int, *extra: str, limit_bytes: int | None = None):
    def limited():
        # writes past the limit fail with EFBIG instead of killing the process (SIGXFSZ)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return subprocess.Popen([*node_command("heli_control", "recorder"), "--ros-args",
                             "-p", f"bag_path:={bag}", *extra], env=isolated_env(offset),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True,
                            preexec_fn=limited if limit_bytes else None)


@pytest.mark.ros
def test_recorder_that_cannot_finish_its_bag_exits_1(tmp_path):
    """The bag's file may grow no further than what the recorder wrote at start (RLIMIT_FSIZE):
    closing it on SIGINT fails, which it says, with exit status 1."""
    # what a recorder writes before it says it records (the MCAP header, schemas, channels)
    probe = _recorder(tmp_path / "probe", 22)
    _wait_recording(probe)
    start_size = sum(f.stat().st_size for f in (tmp_path / "probe").glob("*.mcap"))
    probe.send_signal(signal.SIGINT)
    assert probe.wait(60) == OK
    limited = _recorder(tmp_path / "bag", 22, limit_bytes=start_size + 256)
    _wait_recording(limited)
    limited.send_signal(signal.SIGINT)
    out, _ = limited.communicate(timeout=60)
    assert limited.returncode == FAILED, out
    assert "finishing" in out and "failed" in out and "Traceback" not in out, out


def _wait_recording(p: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until the recorder's output says it records (read line by line from its pipe)."""
    deadline = time.monotonic() + timeout
    for line in p.stdout:
        if "recording " in line:
            return
        assert time.monotonic() < deadline, "the recorder did not start recording"
    pytest.fail(f"the recorder exited ({p.wait()}) before recording")


@pytest.mark.ros
def test_recorder_refuses_an_existing_bag_without_overwrite(tmp_path):
    """Status 2 for a bad parameter (the row's other test) also covers a bag path in use."""
    bag = tmp_path / "bag"
    first = _recorder(bag, 23)
    _wait_recording(first)
    first.send_signal(signal.SIGINT)
    assert first.wait(60) == OK
    again = _recorder(bag, 23)
    out, _ = again.communicate(timeout=60)
    assert again.returncode == BAD_ARGUMENTS, out
    assert "the directory exists and is not empty" in out and "Traceback" not in out, out


@pytest.mark.ros
def test_launcher_past_its_timeout_exits_124_and_stops_every_node(tmp_path):
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "heli_control.tools.launch_sil", "--mode",
                          "lockstep", "--duration", "25", "--no-record", "--no-analysis",
                          "--timeout", "3", "--out", str(out)], env=isolated_env(24),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    text, _ = p.communicate(timeout=120)
    assert p.returncode == WALL_TIMEOUT, text
    assert "run exceeded 3 s of wall time: stopping" in text, text
    assert_no_orphans(out)
