"""``python -m heli_control.tools.jitter_floor --rate-hz 1000 --duration 5``: the realtime loops'
timing floor.

The realtime plant's clock is a :class:`heli_msgs_py.runtime.periodic_loop.PeriodicLoop` (absolute
deadlines, 1 µs timer slack, a short GIL switch interval); the controller computes on each
odometry the plant publishes from it. This runs the same loop with nothing to do (no ROS, no
callback work) for ``--duration`` seconds and prints its period statistics
(:class:`heli_msgs_py.runtime.jitter.PeriodStats`) as one JSON line: what this machine's
scheduler and timers give a loop before the stack adds anything. The bench starts it with the
scheduling the launcher gives the plant (SCHED_FIFO where permitted), in the same run as the
realtime graph, and reports each loop's p99 period error as a ratio to it.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

from heli_msgs_py.runtime.periodic_loop import PeriodicLoop


def measure(rate_hz: float, duration_s: float) -> dict:
    """Period statistics of an idle PeriodicLoop at ``rate_hz`` over ``duration_s``."""
    period_s = 1.0 / rate_hz
    n_ticks = max(3, int(round(duration_s * rate_hz)))
    done = threading.Event()
    loop: PeriodicLoop

    def tick(_now: float) -> bool:
        if loop.stats.ticks >= n_ticks:
            done.set()
            return False
        return True

    # Named before it starts: its first tick (one period on) reads it, whenever this thread
    # gets the core back.
    loop = PeriodicLoop(period_s, tick, "jitter-floor")
    loop.start()
    limit_s = duration_s * 3 + 5.0
    give_up = time.monotonic() + limit_s
    while not done.wait(0.05):
        if loop.running and time.monotonic() < give_up:
            continue
        if done.is_set():
            break
        loop.stop()
        why = f" ({loop.error!r})" if loop.error is not None else f" in {limit_s:g} s"
        raise RuntimeError(f"the loop made {loop.stats.ticks} of {n_ticks} ticks{why}")
    loop.stop()
    return loop.stats.summary()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m heli_control.tools.jitter_floor",
                                 description=__doc__.split("\n\n")[1])
    ap.add_argument("--rate-hz", type=float, required=True, help="loop rate (Hz), > 0")
    ap.add_argument("--duration", type=float, default=5.0, help="seconds of ticks (> 0)")
    args = ap.parse_args(argv)
    if not args.rate_hz > 0 or not args.duration > 0:
        ap.error("--rate-hz and --duration must be > 0")
    try:
        stats = measure(args.rate_hz, args.duration)
    except RuntimeError as exc:
        print(f"jitter_floor: error: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(stats))
    return 0


if __name__ == "__main__":
    sys.exit(main())
