"""Helpers for tests that run the node graph as processes: finish a launcher, stop a process group,
check that no node is left running, wait until the plant flies on commands."""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import time

import pytest


def finish(p: subprocess.Popen, timeout: float) -> str:
    """The launcher's output once it exits 0 (fails the test with the output otherwise, or on a
    hang)."""
    try:
        out, _ = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, _ = p.communicate()
        pytest.fail(f"launcher did not finish in {timeout} s:\n{out}")
    assert p.returncode == 0, out
    return out


def stop(p: subprocess.Popen, grace_s: float = 10.0) -> None:
    """SIGINT the process group, then SIGKILL after ``grace_s``."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGINT)
            p.wait(timeout=grace_s)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is not running
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def assert_no_orphans(out_dir: Path) -> None:
    pids = json.loads((out_dir / "pids.json").read_text())
    deadline = time.monotonic() + 5
    left = list(pids)
    while left and time.monotonic() < deadline:
        left = [n for n, pid in pids.items() if alive(pid)]
        time.sleep(0.1)
    assert not left, f"processes left running: {left}"


def _still_running(proc: subprocess.Popen | None, what: str) -> None:
    """Fail the test, with the launcher's output, if it has already exited."""
    if proc is not None and proc.poll() is not None:
        out = proc.stdout.read() if proc.stdout else ""
        pytest.fail(f"the launcher exited ({proc.returncode}) before {what}:\n{out}")


def wait_for_pids(out: Path, timeout: float = 60.0,
                  proc: subprocess.Popen | None = None) -> Path:
    """DIR/pids.json once the launcher has written it (fails the test after ``timeout`` or if
    ``proc``, the launcher, exits first)."""
    pids = out / "pids.json"
    deadline = time.monotonic() + timeout
    while not pids.exists():
        _still_running(proc, "starting the nodes")
        if time.monotonic() > deadline:
            pytest.fail(f"no {pids} after {timeout:g} s")
        time.sleep(0.05)
    return pids


def wait_for_line(log: Path, text: str, timeout: float = 60.0,
                  proc: subprocess.Popen | None = None) -> str:
    """The first line of ``log`` that contains ``text``, once there (fails the test after
    ``timeout``, or if ``proc`` exits first, with the log's end)."""
    deadline = time.monotonic() + timeout
    while True:
        content = log.read_text(errors="replace") if log.exists() else ""
        for line in content.splitlines():
            if text in line:
                return line
        _still_running(proc, f"{log.name} said {text!r}")
        if time.monotonic() > deadline:
            pytest.fail(f"{log} did not say {text!r} in {timeout:g} s; it ends:\n"
                        + "\n".join(content.splitlines()[-20:]))
        time.sleep(0.05)


def log_time(line: str) -> float:
    """The wall-clock stamp (s since the epoch) of a ROS log line ``[LEVEL] [stamp] [node]: ``."""
    return float(line.split("[")[2].split("]")[0])


def wait_until_flying(out: Path, timeout: float = 60.0,
                      proc: subprocess.Popen | None = None) -> dict:
    """Wait until the plant flies on commands (its log: "commands arriving", in lockstep at its
    first step, in realtime at the first command); returns {node: pid}."""
    pids = wait_for_pids(out, timeout, proc)
    wait_for_line(out / "logs" / "plant.log", "commands arriving", timeout, proc)
    return json.loads(pids.read_text())


def realtime_plant_time_s(out: Path) -> float:
    """A realtime plant's simulated time now: the wall time since it started flying (its log)."""
    line = wait_for_line(out / "logs" / "plant.log", "commands arriving")
    return time.time() - log_time(line)


def wait_for_realtime_plant_time(out: Path, t_s: float, proc: subprocess.Popen | None = None,
                                 timeout: float = 60.0) -> float:
    """Wait until a realtime plant has flown ``t_s`` on commands; its time then (fails the test
    after ``timeout`` or if ``proc`` exits first)."""
    wait_until_flying(out, timeout, proc)
    deadline = time.monotonic() + timeout
    while (now := realtime_plant_time_s(out)) < t_s:
        _still_running(proc, f"the plant flew {t_s:g} s")
        if time.monotonic() > deadline:
            pytest.fail(f"the plant did not reach t = {t_s:g} s in {timeout:g} s")
        time.sleep(0.02)
    return now


def rosbags_messages(bag: Path) -> list[tuple]:
    """(topic, log time ns, decoded message) of every message, read with rosbags (independent of
    rclpy), types built from the bag's own definitions."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.EMPTY)
    out = []
    with Reader(bag) as r:
        for c in r.connections:
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        for c, t, raw in r.messages():
            out.append((c.topic, t, store.deserialize_cdr(raw, c.msgtype)))
    return out
