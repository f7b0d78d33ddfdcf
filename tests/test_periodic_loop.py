"""The realtime plant's clock (heli_msgs_py.runtime.periodic_loop) and the launcher's scheduling
choices."""

from __future__ import annotations

import os
import threading
import time

import pytest

from heli_control.graph import processes
from heli_msgs_py.runtime.periodic_loop import PeriodicLoop


def test_ticks_stay_on_the_absolute_grid_after_an_overrun():
    period = 0.02
    seen = []
    done = threading.Event()

    def tick(now):
        seen.append(now)
        if len(seen) == 3:
            time.sleep(3.5 * period)      # one tick overruns three and a half periods
        if len(seen) == 12:
            done.set()
            return False
        return True

    loop = PeriodicLoop(period, tick).start()
    assert done.wait(5.0)
    loop.stop()
    t0 = loop.t0
    # After the overrun the missed deadlines are skipped, not replayed in a burst: the tick after
    # it comes at once (late), then every tick is on t0 + k T again.
    gaps = [b - a for a, b in zip(seen, seen[1:])]
    assert gaps[2] >= 3.4 * period
    assert all(g > 0.5 * period for g in gaps[4:])
    phases = [((t - t0) / period) % 1.0 for t in seen[5:]]
    assert all(min(p, 1 - p) < 0.4 for p in phases), phases
    assert loop.stats.ticks == len(seen) and loop.stats.last == seen[-1] and not loop.running


def test_a_failing_callback_stops_the_loop_and_is_kept():
    def tick(now):
        raise RuntimeError("boom")
    loop = PeriodicLoop(0.005, tick).start()
    deadline = time.monotonic() + 2.0
    while loop.running and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not loop.running and isinstance(loop.error, RuntimeError)


_LOOP_PRIORITY_PROBE = """
import json, os, threading, time
from heli_msgs_py.runtime.periodic_loop import PeriodicLoop
if {fifo}:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
seen = {{}}
def tick(now):
    seen["policy"], seen["level"] = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    return False
loop = PeriodicLoop(0.001, tick).start()
time.sleep(0.2)
print(json.dumps({{**seen, "reported": loop.fifo_priority,
                   "main": os.sched_getparam(0).sched_priority}}))
"""


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling API")
@pytest.mark.parametrize("fifo", [True, False])
def test_the_loop_thread_runs_one_level_above_its_process(fifo):
    """Under SCHED_FIFO the loop thread (and only it) runs one level above the process's other
    threads; under normal scheduling it stays as it is. In a child process of its own."""
    import json
    import subprocess
    import sys
    # CI runs as root; elsewhere the suite needs SCHED_FIFO permitted (root, CAP_SYS_NICE or an
    # rtprio limit), as the realtime graph does to be judged
    assert not fifo or processes.realtime_priority_allowed(20), (
        "SCHED_FIFO is not permitted here: run as root, with CAP_SYS_NICE or an rtprio limit")
    out = subprocess.run([sys.executable, "-c", _LOOP_PRIORITY_PROBE.format(fifo=fifo)],
                         capture_output=True, text=True, timeout=30, check=True).stdout
    got = json.loads(out)
    if fifo:
        assert got == {"policy": os.SCHED_FIFO, "level": 21, "reported": 21, "main": 20}
    else:
        assert got == {"policy": os.sched_getscheduler(0), "level": 0, "reported": 0,
                       "main": 0}


def test_a_non_positive_period_is_refused():
    with pytest.raises(ValueError, match="period"):
        PeriodicLoop(0.0, lambda now: True)


def test_scheduling_of_the_nodes():
    # the chain under SCHED_FIFO in both modes (in realtime plant > controller > observer), the
    # rest niced.
    for exe in processes.CRITICAL_PATH:
        assert processes.scheduling(exe, "realtime", 50) is not None
        assert processes.scheduling(exe, "lockstep", 50) is not None
        assert processes.scheduling(exe, "realtime", 0) is None
    assert [processes.fifo_priority(e, "realtime", 50)
            for e in ("plant", "controller", "observer")] == [51, 50, 49]
    assert {processes.fifo_priority(e, "lockstep", 50) for e in processes.CRITICAL_PATH} == {50}
    # the lowest priority stays a valid SCHED_FIFO level
    assert processes.fifo_priority("observer", "realtime", 1) == 1
    for exe in processes.OFF_CRITICAL_PATH:
        assert processes.scheduling(exe, "lockstep", 50) is not None
        assert processes.fifo_priority(exe, "lockstep", 50) == 0
    # its horizon feeds every command
    assert processes.scheduling("trajectory", "realtime", 50) is None
    assert processes.realtime_priority_allowed(0) == 0
    with pytest.raises(SystemExit, match="1-99"):
        processes.realtime_priority_allowed(120)


class _Scheduler:
    """os.sched_setscheduler and os.nice recorded instead of applied; ``permitted`` False makes
    SCHED_FIFO fail as it does without CAP_SYS_NICE."""

    def __init__(self, monkeypatch, permitted: bool = True) -> None:
        self.calls: list[tuple] = []
        self.permitted = permitted
        monkeypatch.setattr(os, "sched_setscheduler", self._set)
        monkeypatch.setattr(os, "nice", lambda n: self.calls.append(("nice", n)) or n)

    def _set(self, pid, policy, param) -> None:
        if policy == os.SCHED_FIFO and not self.permitted:
            raise PermissionError(1, "Operation not permitted")
        self.calls.append(("sched", pid, policy, param.sched_priority))


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling API")
def test_the_launchers_children_get_their_scheduling(monkeypatch):
    """What each child's preexec_fn applies (the calls, with the scheduler monkeypatched): the
    chain SCHED_FIFO at the priority (in realtime the plant one above, the observer one below
    the controller), the recorder 10 below, the background nodes niced."""
    sched = _Scheduler(monkeypatch)
    for exe, mode, want in (("plant", "realtime", 11), ("plant", "lockstep", 10),
                            ("controller", "realtime", 10), ("observer", "realtime", 9),
                            ("observer", "lockstep", 10), ("controller", "lockstep", 10),
                            ("recorder", "lockstep", 1), ("visualization", "realtime", 1)):
        sched.calls.clear()
        processes.scheduling(exe, mode, 10)()
        assert sched.calls == [("sched", 0, os.SCHED_FIFO, want)], (exe, mode)
    for exe, mode in (("monitor", "lockstep"), ("monitor", "realtime"),
                      ("trajectory", "lockstep"), ("foxglove_bridge", "realtime")):
        sched.calls.clear()
        processes.scheduling(exe, mode, 10)()
        assert sched.calls == [("nice", processes.BACKGROUND_NICENESS)], (exe, mode)


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling API")
@pytest.mark.parametrize("permitted", [True, False])
def test_the_priority_probe_says_what_it_may_use(monkeypatch, capsys, permitted):
    """Permitted: the priority, the probe undone (back to the scheduling it found). Not: 0 and
    one line saying why and what to do."""
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    sched = _Scheduler(monkeypatch, permitted)
    got = processes.realtime_priority_allowed(10)
    if permitted:
        assert got == 10 and capsys.readouterr().err == ""
        assert sched.calls == [("sched", 0, os.SCHED_FIFO, 10), ("sched", 0, *before)]
    else:
        err = capsys.readouterr().err
        assert got == 0 and err.count("\n") == 1 and "CAP_SYS_NICE" in err, err
        assert sched.calls == []


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling API")
def test_the_priority_probe_leaves_the_launcher_as_it_was():
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    got = processes.realtime_priority_allowed(10)
    assert got == 10      # permitted here (test_the_loop_thread_runs_one_level_above_its_process)
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
