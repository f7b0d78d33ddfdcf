"""CPU time of the bench's processes: read from /proc/<pid>/stat, sampled while they live."""

from __future__ import annotations

import os
import threading
import time


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of a process (/proc/<pid>/stat), or None once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            # after "pid (comm)": comm may hold spaces
            fields = fh.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class CpuSampler(threading.Thread):
    """Samples the CPU time of named processes every ``period_s``.

    Processes exit at the end of a run, so the totals are taken while they live. ``pids`` is a
    dict or a callable giving one (or None yet).
    """

    def __init__(self, pids, period_s: float = 0.1):
        super().__init__(daemon=True)
        self.pids, self.period_s = pids, period_s
        self.samples: list[tuple[float, dict[str, float]]] = []
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            pids = self.pids() if callable(self.pids) else self.pids
            if pids:
                now = time.time()
                cpu = {n: c for n, p in pids.items() if (c := cpu_seconds(p)) is not None}
                self.samples.append((now, cpu))
            self._halt.wait(self.period_s)

    def stop(self) -> None:
        self._halt.set()
        self.join()

    def rates(self, t0: float, t1: float) -> dict[str, float]:
        """CPU seconds per wall second of each process over [t0, t1], between the samples that
        bracket it (the last at or before t0, the first at or after t1; inner ones where the
        process was gone)."""
        out = {}
        names = set().union(*(c for _, c in self.samples)) if self.samples else set()
        for n in sorted(names):
            pts = [(t, c[n]) for t, c in self.samples if n in c]
            before = [p for p in pts if p[0] <= t0]
            after = [p for p in pts if p[0] >= t1]
            a = before[-1] if before else next((p for p in pts if p[0] > t0), None)
            b = after[0] if after else next((p for p in reversed(pts) if p[0] < t1), None)
            if a is not None and b is not None and b[0] > a[0]:
                out[n] = (b[1] - a[1]) / (b[0] - a[0])
        return out
