"""A fixed-rate loop on absolute deadlines, in its own thread: the realtime plant's clock.

Why not an rclpy wall timer: a 1 kHz rclpy timer in an EventsExecutor ticks
well below its rate with period errors of several periods (docs/performance.md):
its callback shares the executor with every subscription, and each late tick
shifts the next one. This loop sleeps to the
absolute deadline t0 + k T (``time.sleep`` is ``clock_nanosleep`` on Linux), so
a late tick does not move the following ones; the thread's timer slack is set
to 1 µs (Linux' default of 50 µs is added to every wake-up); and the
interpreter's GIL switch interval is shortened so a waking loop thread waits at
most ~0.1 ms for a callback running in the executor thread. Under SCHED_FIFO
the thread raises itself one level above the rest of its process (the executor
and the DDS threads, which a message arriving at a deadline wakes at the same
moment), so it never waits for a core behind them. A tick that
overruns by whole periods is not replayed here: the callback is told the tick
time and catches up itself (the plant integrates every substep that is due).

Plain threading, no rclpy: the callback may publish (rclpy publishers are
thread-safe).
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys
import threading
import time
from typing import Callable

from heli_msgs_py.runtime.jitter import PeriodStats

_PR_SET_TIMERSLACK = 29
#: GIL switch interval for a process that runs a periodic loop (s); Python's default is 5 ms.
SWITCH_INTERVAL_S = 5e-5


def above_own_process() -> int:
    """Under SCHED_FIFO, the calling thread one priority level above the one it has (which its
    process's other threads share); the new level, or 0 where the thread is not SCHED_FIFO or
    may not change it."""
    try:
        if os.sched_getscheduler(0) != os.SCHED_FIFO:   # 0: the calling thread, on Linux
            return 0
        level = min(99, os.sched_getparam(0).sched_priority + 1)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(level))
        return level
    except (OSError, AttributeError):
        return 0


def set_timer_slack(ns: int) -> bool:
    """prctl(PR_SET_TIMERSLACK) for the calling thread; False where it is not available."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


class PeriodicLoop:
    """Calls ``callback(now_monotonic_s)`` every ``period_s`` on absolute deadlines until stopped.

    ``stats`` counts the wake-up times (monotonic s) into the jitter statistics, in fixed
    memory however long the loop runs. ``callback`` returning False stops the loop.
    """

    def __init__(self, period_s: float, callback: Callable[[float], bool | None],
                 name: str = "periodic-loop") -> None:
        if not period_s > 0.0:
            raise ValueError(f"period must be positive, got {period_s!r}")
        self.period_s = float(period_s)
        self.callback = callback
        self.stats = PeriodStats(self.period_s)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.error: BaseException | None = None
        self.t0: float | None = None
        #: The loop thread's SCHED_FIFO level once it runs (0: not SCHED_FIFO).
        self.fifo_priority = 0

    def start(self, t0: float | None = None) -> "PeriodicLoop":
        """Start ticking at t0 + T, t0 + 2T, ... (t0: a time.monotonic() value, default now)."""
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL_S))
        # What exists now (modules, parameters, the model) is never garbage: keep it out of the
        # collector's full passes, which otherwise pause the interpreter for milliseconds.
        gc.freeze()
        self.t0 = time.monotonic() if t0 is None else float(t0)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    @property
    def running(self) -> bool:
        return self._thread.is_alive() and not self._stop.is_set()

    def _run(self) -> None:
        set_timer_slack(1000)
        self.fifo_priority = above_own_process()
        k = 0
        t0 = self.t0
        try:
            while not self._stop.is_set():
                k += 1
                deadline = t0 + k * self.period_s
                delay = deadline - time.monotonic()
                if delay > 0.0:
                    time.sleep(delay)
                else:
                    # Overrun by whole periods: skip the missed deadlines (the callback catches
                    # up from the time it is given), keep the grid.
                    k = max(k, int((time.monotonic() - t0) / self.period_s))
                now = time.monotonic()
                if self._stop.is_set():
                    break
                self.stats.add(now)
                if self.callback(now) is False:
                    break
        except BaseException as exc:  # reported by the owner (a node logs it and ends the run)
            self.error = exc
        finally:
            self._stop.set()
