"""How fast this host runs the interpreter right now: a fixed pure-Python loop, timed.

On a shared virtual machine another tenant's load does not show in the load average, but it shows
as a slower interpreter. The bench prints the probe with each round; the soak samples it through
the flight, so a loop tail that rises with the probe is the host's, not the run's.
"""

from __future__ import annotations

import math
import os
import time

#: Iterations of the host probe's fixed pure-Python loop (milliseconds on an idle core).
HOST_PROBE_ITERATIONS = 200_000


def host_probe_ns(repeats: int = 3) -> float:
    """Nanoseconds per iteration of a fixed pure-Python loop, best of ``repeats``: how fast this
    host runs the interpreter at the moment (another tenant's load on a shared host does not show
    in the load average, but it shows here)."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        acc = 0
        for i in range(HOST_PROBE_ITERATIONS):
            acc += i & 7
        best = min(best, time.perf_counter() - t0)
    return 1e9 * best / HOST_PROBE_ITERATIONS


def host_state() -> dict:
    """The load average and the host probe, now."""
    return {"load_average": list(os.getloadavg()), "probe_ns_per_iteration": host_probe_ns()}


def host_line(state: dict) -> str:
    """``host_state`` as printed with each round."""
    return (f"load average {' '.join(f'{v:.1f}' for v in state['load_average'])}, "
            f"host probe {state['probe_ns_per_iteration']:.0f} ns per Python loop iteration")


def cpu_pressure_us() -> float | None:
    """Total time (µs) some runnable task of this machine has waited for a CPU since boot (Linux
    pressure stall information, ``/proc/pressure/cpu``), or None where the kernel has none."""
    try:
        with open("/proc/pressure/cpu") as fh:
            some = fh.readline().split()
    except OSError:
        return None
    fields = dict(f.split("=") for f in some[1:])
    return float(fields["total"]) if "total" in fields else None
