"""Faults switched while flying, over DDS: the plant node applies a fault schedule at the offline
loop's samples, takes faults commanded by SetParameters at its next sample, refuses a bad one with
the reason, and reports each switch as an event (``events``, the plant's final status,
metrics.json); a fault commanded in lockstep replays offline as the same fault scheduled at the
sample its event names, bit for bit."""

from __future__ import annotations

import json
from pathlib import Path
import re
import subprocess
import sys

from graph_run import assert_no_orphans, finish, rosbags_messages, wait_for_line
import numpy as np
import pytest
from ros_env import isolated_env

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_sim.physics.faults import FaultConfig

pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]

COMMANDER = Path(__file__).with_name("fault_commander.py")


def _launch(out: Path, *args: str, offset: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--out", str(out),
           "--no-analysis", "--seed", "1", *args]
    return subprocess.Popen(cmd, env=isolated_env(offset), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _commander(spec: dict, offset: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(COMMANDER), json.dumps(spec)],
                            env=isolated_env(offset), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _commander_result(p: subprocess.Popen, timeout: float = 120) -> dict:
    out, _ = p.communicate(timeout=timeout)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert lines, out
    return json.loads(lines[-1])


def _offline(duration_s: float, schedule: str):
    faults = FaultConfig.from_parameters({"faults.schedule": schedule})
    return simulate(RunConfig.from_files(seed=1, duration_s=duration_s, faults=faults,
                                         control_rate_hz=200.0), engine="python")


def _assert_same_flight(out: Path, off) -> None:
    ts = np.load(out / "timeseries.npz")
    assert ts["x"].shape == off.x.shape
    assert np.max(np.abs(ts["x"] - off.x)) < 1e-9     # the wire's quaternion round-off
    assert np.array_equal(ts["u"], off.u)


def test_schedule_in_lockstep_equals_offline(tmp_path):
    """Three overlapping windows: the node graph switches at the offline loop's samples, with its
    events, in metrics.json as offline."""
    schedule = "gust_1_cos@1-2 command_drop_20pct@0.5-1.5 odometry_noise@1.2-1.6"
    out = tmp_path / "ls"
    faults = [a for entry in schedule.split() for a in ("--fault", entry)]
    text = finish(_launch(out, "--duration", "2", "--control-rate-hz", "200", "--no-record",
                          *faults, offset=61), 300)
    off = _offline(2.0, schedule)
    _assert_same_flight(out, off)
    m = json.loads((out / "metrics.json").read_text())
    assert m["fault_events"] == off.fault_events, text
    assert [e["k"] for e in m["fault_events"]] == [100, 200, 240, 300, 320, 400]
    assert_no_orphans(out)


def test_commanded_fault_in_lockstep_replays_offline(tmp_path):
    """faults.command_drop_rate 0.2 by SetParameters mid-run: its event names the sample it
    took effect at; the offline run with command_drop_20pct scheduled at that sample is the same
    flight. A value out of range is refused with the reason, and makes no event; so is a
    measurement fault, as this run does not publish the truth."""
    out = tmp_path / "cmd"
    commander = _commander({"steps": [
        {"at_s": 0.3, "set": {"faults.odometry_drop_rate": 2.0}},
        {"at_s": 0.3, "set": {"faults.odometry_noise_std": [0.01, 0.0, 0.0, 0.0]}},
        {"at_s": 0.5, "set": {"faults.command_drop_rate": 0.2}}],
        "events": 1, "timeout_s": 120}, offset=62)
    text = finish(_launch(out, "--duration", "5", "--control-rate-hz", "200", offset=62), 300)
    got = _commander_result(commander)
    bad, measured, good = got["steps"]
    assert not bad["successful"] and bad["reasons"][0], got
    assert not measured["successful"] and "publish_truth" in measured["reasons"][0], got
    assert good["successful"], got
    m = json.loads((out / "metrics.json").read_text())
    events = m["fault_events"]
    assert len(events) == 1, events
    e = events[0]
    assert (e["fault"], e["kind"], e["cause"]) == ("faults.command_drop_rate", "onset",
                                                    "command"), e
    assert got["events"] == events       # the latched topic says the same
    k = e["k"]
    assert 0.5 * 200 <= k < 5 * 200, text
    off = _offline(5.0, f"command_drop_20pct@{e['t_s']!r}")
    assert [(x["k"], x["kind"]) for x in off.fault_events] == [(k, "onset")]
    _assert_same_flight(out, off)
    assert m["plant_end"]["commands_dropped"] == off.fault_counts["commands_dropped"] > 0
    assert_no_orphans(out)


def test_commanded_fault_in_realtime(tmp_path):
    """Realtime: a fault set mid-flight appears on ``events`` one sample after the sample the
    plant was at when it accepted it; setting the default back clears it."""
    out = tmp_path / "rt"
    commander = _commander({"steps": [
        {"at_s": 1.0, "set": {"faults.command_drop_rate": 0.2}},
        {"at_s": 2.0, "set": {"faults.command_drop_rate": 0.0}}],
        "events": 2, "timeout_s": 120}, offset=63)
    proc = _launch(out, "--mode", "realtime", "--duration", "4", offset=63)
    wait_for_line(out / "logs" / "plant.log", "faults commanded at sample", 90, proc)
    text = finish(proc, 300)
    got = _commander_result(commander)
    assert all(s["successful"] for s in got["steps"]), got
    log = (out / "logs" / "plant.log").read_text()
    accepted = [int(k) for k in re.findall(r"faults commanded at sample (-?\d+)", log)]
    events = got["events"]
    assert [(e["kind"], e["cause"]) for e in events] == [("onset", "command"),
                                                          ("clear", "command")], (events, text)
    assert len(accepted) == 2, log
    for e, k in zip(events, accepted):
        assert e["k"] == k + 1, (e, k)     # within one control period of the acceptance
    m = json.loads((out / "metrics.json").read_text())
    assert m["fault_events"] == events
    # and in the bag, stamped with their samples (read with rosbags, apart from rclpy)
    in_bag = [(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
               {kv.key: kv.value for kv in status.values})
              for topic, _, msg in rosbags_messages(out / "bag") if topic == "/events"
              for status in msg.status]
    assert [(int(v["k"]), v["kind"], stamp) for stamp, v in in_bag] == [
        (e["k"], e["kind"], e["k"] * 5_000_000) for e in events]     # 200 Hz realtime
    assert_no_orphans(out)
