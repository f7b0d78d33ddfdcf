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
    assert loop.ticks == seen and not loop.running


def test_a_failing_callback_stops_the_loop_and_is_kept():
    def tick(now):
        raise RuntimeError("boom")
    loop = PeriodicLoop(0.005, tick).start()
    deadline = time.monotonic() + 2.0
    while loop.running and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not loop.running and isinstance(loop.error, RuntimeError)


def test_a_non_positive_period_is_refused():
    with pytest.raises(ValueError, match="period"):
        PeriodicLoop(0.0, lambda now: True)


def test_scheduling_of_the_nodes():
    # the chain under SCHED_FIFO in both modes (the plant one level higher in realtime), the rest
    # niced.
    for exe in processes.CRITICAL_PATH:
        assert processes.scheduling(exe, "realtime", 50) is not None
        assert processes.scheduling(exe, "lockstep", 50) is not None
        assert processes.scheduling(exe, "realtime", 0) is None
    for exe in processes.OFF_CRITICAL_PATH:
        assert processes.scheduling(exe, "lockstep", 50) is not None
    # its horizon feeds every command
    assert processes.scheduling("trajectory", "realtime", 50) is None
    assert processes.realtime_priority_allowed(0) == 0
    with pytest.raises(SystemExit, match="1-99"):
        processes.realtime_priority_allowed(120)


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling API")
def test_the_chain_gets_its_priorities_in_a_child():
    import subprocess
    import sys
    if processes.realtime_priority_allowed(10) == 0:
        pytest.skip("SCHED_FIFO not permitted here")
    probe = [sys.executable, "-c",
             "import os; print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)"]
    for exe, mode, want in (("plant", "realtime", 11), ("plant", "lockstep", 10),
                            ("controller", "realtime", 10), ("recorder", "lockstep", 1)):
        out = subprocess.run(probe, preexec_fn=processes.scheduling(exe, mode, 10),
                             capture_output=True, text=True)
        assert out.stdout.split() == [str(os.SCHED_FIFO), str(want)], (exe, mode, out.stdout,
                                                                        out.stderr)
    out = subprocess.run([sys.executable, "-c", "import os; print(os.nice(0))"],
                         preexec_fn=processes.scheduling("monitor", "lockstep", 10),
                         capture_output=True, text=True)
    assert int(out.stdout) == os.nice(0) + processes.BACKGROUND_NICENESS


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling API")
def test_the_priority_probe_leaves_the_launcher_as_it_was():
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    got = processes.realtime_priority_allowed(10)
    assert got in (0, 10)
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
