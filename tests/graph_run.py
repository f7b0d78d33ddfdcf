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


def wait_for_pids(out: Path, timeout: float = 60.0) -> Path:
    pids = out / "pids.json"
    deadline = time.monotonic() + timeout
    while not pids.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    return pids


def wait_until_flying(out: Path, timeout: float = 60.0) -> dict:
    """Wait for pids.json and for the plant to fly on commands; returns {node: pid}."""
    pids = wait_for_pids(out, timeout)
    plant_log = out / "logs" / "plant.log"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and "commands arriving" not in plant_log.read_text():
        time.sleep(0.1)
    return json.loads(pids.read_text())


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
