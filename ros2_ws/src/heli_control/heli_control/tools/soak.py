"""``scripts/bench.sh --soak SECONDS``: a long realtime flight, its memory and its loops' tails.

The realtime graph (recorder on, no analysis) hovers for ``SECONDS``; every few seconds each
node's resident memory is read from ``/proc/<pid>/statm``. Reported: each node's RSS slope (MB per
minute, least squares over the flight's samples after its first minute, start-up excluded; after
the first quarter of a soak shorter than four minutes; the flight from the plant's first command
to its end, as its log stamps them), each realtime loop's p99 period error in its
first and last minute (metrics.json's ``per_minute``, same run) and whether the bag reads back
whole. The bench flies its other graph runs the same way (:func:`fly_graph`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

import numpy as np

from heli_control.tools.host_probe import cpu_pressure_us, host_probe_ns

#: Seconds between two memory samples.
RSS_PERIOD_S = 2.0
#: Samples before this (s after the first) are start-up, left out of the slope.
SETTLE_S = 60.0
#: Targets of a soak: RSS slope per node (MB/min), last minute's p99 against the first's.
RSS_SLOPE_TARGET_MB_PER_MIN = 0.5
TAIL_GROWTH_TARGET = 1.5
#: Seconds between two samples of the host (probe and CPU pressure).
HOST_PERIOD_S = 10.0
#: The realtime loops the soak reports (metrics.json keys).
LOOPS = ("plant_loop", "controller_loop")


def rss_bytes(pid: int) -> int | None:
    """Resident set size of a process (/proc/<pid>/statm), or None once it is gone."""
    try:
        with open(f"/proc/{pid}/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, IndexError, ValueError):
        return None


class RssSampler(threading.Thread):
    """Samples the RSS of named processes every ``period_s``; ``pids`` is a callable giving
    ``{name: pid}`` (or None before the processes exist)."""

    def __init__(self, pids, period_s: float = RSS_PERIOD_S) -> None:
        super().__init__(daemon=True)
        self.pids, self.period_s = pids, period_s
        #: name -> [(time.time(), bytes), ...]
        self.samples: dict[str, list[tuple[float, int]]] = {}
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            for name, pid in (self.pids() or {}).items():
                rss = rss_bytes(pid)
                if rss is not None:
                    self.samples.setdefault(name, []).append((time.time(), rss))
            self._halt.wait(self.period_s)

    def stop(self) -> None:
        self._halt.set()
        self.join()


class HostSampler(threading.Thread):
    """Samples the host every ``period_s``: one host probe (ns per Python loop iteration) and the
    machine's CPU pressure (µs waited for a CPU since boot). Per minute of the flight, the
    fastest probe says how fast the host ran the interpreter, the pressure how long this
    machine's tasks queued for its cores: a loop tail that rises with either is the machine's
    load, one that rises alone is the run's."""

    def __init__(self, period_s: float = HOST_PERIOD_S) -> None:
        super().__init__(daemon=True)
        self.period_s = period_s
        #: [(time.time(), probe ns, pressure µs or None), ...]
        self.samples: list[tuple[float, float, float | None]] = []
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            self.samples.append((time.time(), host_probe_ns(repeats=1), cpu_pressure_us()))
            self._halt.wait(self.period_s)

    def stop(self) -> None:
        self._halt.set()
        self.join()

    def per_minute(self, t0: float, minutes: int) -> list[dict]:
        """Minute by minute from ``t0``: the fastest probe and the share of the minute some task
        waited for a CPU (None where a minute has too few samples)."""
        out = []
        for i in range(minutes):
            inside = [s for s in self.samples if t0 + 60 * i <= s[0] < t0 + 60 * (i + 1)]
            probe = min((s[1] for s in inside), default=None)
            waits = [s for s in inside if s[2] is not None]
            pressure = ((waits[-1][2] - waits[0][2]) / 1e6 / (waits[-1][0] - waits[0][0])
                        if len(waits) >= 2 and waits[-1][0] > waits[0][0] else None)
            out.append({"probe_ns": probe, "cpu_pressure": pressure})
        return out


def rss_slope_mb_per_min(samples: list[tuple[float, int]], t0: float, t1: float) -> dict:
    """Least-squares slope of RSS against time over the samples in [t0 + settle, t1], where
    settle is :data:`SETTLE_S`, or a quarter of the window if that is shorter than four
    minutes; with the first and last RSS of the window (MB)."""
    settle = min(SETTLE_S, (t1 - t0) / 4)
    pts = np.array([(t, r) for t, r in samples if t0 + settle <= t <= t1], dtype=float)
    if len(pts) < 3:
        return {"samples": len(pts)}
    slope = np.polyfit((pts[:, 0] - pts[0, 0]) / 60.0, pts[:, 1] / 1e6, 1)[0]
    return {"samples": len(pts), "rss_first_mb": pts[0, 1] / 1e6, "rss_last_mb": pts[-1, 1] / 1e6,
            "slope_mb_per_min": float(slope)}


def loop_minutes(loop: dict | None) -> dict:
    """First and last minute's p99 of one loop's ``per_minute`` and their ratio. The last
    minute is the last window of at least half a minute (the run's final window is usually
    cut short), or the last window if none is."""
    windows = (loop or {}).get("per_minute") or []
    if not windows:
        return {}
    first = windows[0]
    whole = [w for w in windows[1:] if w["length_s"] >= 30.0]
    last = whole[-1] if whole else windows[-1]
    return {"minutes": len(windows), "first_p99_frac": first["jitter_p99_frac"],
            "last_p99_frac": last["jitter_p99_frac"],
            "last_over_first": last["jitter_p99_s"] / first["jitter_p99_s"]
            if first["jitter_p99_s"] > 0 else None,
            "p99_frac_per_minute": [w["jitter_p99_frac"] for w in windows]}


def bag_check(bag: Path) -> dict:
    """Reads the whole bag back: messages per topic, or the error that stopped the reading."""
    from heli_control.recording import bag_reader
    counts: dict[str, int] = {}
    try:
        for topic, _type, _msg in bag_reader.iter_messages(bag, log_time_order=False):
            counts[topic] = counts.get(topic, 0) + 1
    except Exception as exc:  # reported, the soak's verdict says so
        return {"readable": False, "error": f"{type(exc).__name__}: {exc}", "counts": counts}
    return {"readable": True, "messages": sum(counts.values()), "counts": counts}


#: What the realtime plant logs when its flight ends (completed, lost, its loop failed).
FLIGHT_ENDS = ("s in realtime", "vehicle lost at", "realtime loop failed")


def _log_stamp(log: Path, *texts: str) -> float | None:
    """The wall-clock stamp of the first line of a ROS log that contains one of ``texts``
    (``[LEVEL] [stamp] [node]: ...``), or None."""
    for line in log.read_text(errors="replace").splitlines():
        if any(t in line for t in texts):
            return float(line.split("[")[2].split("]")[0])
    return None


def pids_of(out: Path):
    """A callable giving the launcher's ``{node: pid}`` of a run in ``out`` (None before it has
    written them)."""
    pids_file = out / "pids.json"
    pids_file.unlink(missing_ok=True)

    def pids():
        try:
            return json.loads(pids_file.read_text())
        except (OSError, ValueError):
            return None
    return pids


def fly_graph(options: list[str], out: Path, env: dict, log: Path, samplers=()) -> dict:
    """Fly the node graph with heli_control.tools.launch_sil and ``options``, the ``samplers``
    (threads with ``stop()``, reading :func:`pids_of` ``out``) running meanwhile; its
    metrics.json (RuntimeError if the run failed)."""
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--no-analysis",
           "--out", str(out), *options]
    for sampler in samplers:
        sampler.start()
    try:
        with open(log, "w") as fh:
            code = subprocess.run(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL).returncode
    finally:
        for sampler in samplers:
            sampler.stop()
    metrics_file = out / "metrics.json"
    if code != 0 or not metrics_file.exists():
        raise RuntimeError(f"{' '.join(options[:2])} run failed (launcher exit code {code}); "
                           f"see {log} and {out / 'logs'}")
    return json.loads(metrics_file.read_text())


def soak_figures(duration_s: float, workdir: Path, env: dict,
                 options: tuple[str, ...] = ()) -> dict:
    """Fly the realtime graph ``duration_s`` (hover, seed 1, recorded; more launcher
    ``options`` if given) and measure it."""
    out = workdir / "soak"
    sampler, host = RssSampler(pids_of(out)), HostSampler()
    m = fly_graph(["--mode", "realtime", "--scenario", "hover", "--seed", "1",
                   "--duration", f"{duration_s:g}", *options], out, env,
                  workdir / "soak_launcher.log", [sampler, host])
    metrics_file = out / "metrics.json"
    # The flight, from the plant's log: from its first command to its end (the monitor's writing
    # of the files afterwards, a peak of its own, is not the flight's memory).
    end = metrics_file.stat().st_mtime
    start = _log_stamp(out / "logs" / "plant.log", "commands arriving") or end - m["wall_time_s"]
    end = _log_stamp(out / "logs" / "plant.log", *FLIGHT_ENDS) or end
    loops = {name: loop_minutes(m.get(name)) for name in LOOPS}
    return {"duration_s": duration_s, "end_reason": m["end_reason"],
            "rms_pos_error_m": m.get("rms_pos_error_m"),
            "rss": {n: rss_slope_mb_per_min(s, start, end) for n, s in sampler.samples.items()},
            # every sample, for a plot: (s from the flight's start, MB)
            "rss_samples": {n: [(round(t - start, 1), round(r / 1e6, 2)) for t, r in s]
                            for n, s in sampler.samples.items()},
            "loops": loops,
            # the machine minute by minute, beside the loops' minutes
            "host_per_minute": host.per_minute(start, max((lp.get("minutes", 0)
                                                          for lp in loops.values()), default=0)),
            "bag": bag_check(out / "bag")}


def targets_met(soak: dict) -> dict:
    """Each soak target, met or not: every node's slope, each loop's tail, the bag."""
    slopes = [r.get("slope_mb_per_min") for r in soak["rss"].values()]
    tails = [lp.get("last_over_first") for lp in soak["loops"].values()]
    return {"rss_slope": all(s is not None and s < RSS_SLOPE_TARGET_MB_PER_MIN for s in slopes),
            "loop_tails": all(t is not None and t <= TAIL_GROWTH_TARGET for t in tails),
            "bag_readable": soak["bag"]["readable"]}


def print_minutes(soak: dict) -> None:
    """Minute by minute: each loop's p99 (% of its period) beside the host probe and the CPU
    pressure, to tell the run's degradation from the machine's load."""
    host = soak.get("host_per_minute") or []
    if not host:
        return
    names = [n for n, lp in soak["loops"].items() if lp]
    print("  minute  " + "  ".join(f"{n.split('_')[0]:>10} p99" for n in names)
          + "   host probe   CPU pressure")
    for i, h in enumerate(host):
        p99 = [soak["loops"][n]["p99_frac_per_minute"] for n in names]
        cells = [f"{100 * p[i]:12.1f} %" if i < len(p) else f"{'':14}" for p in p99]
        probe = "     -" if h["probe_ns"] is None else f"{h['probe_ns']:6.0f}"
        waits = "     -" if h["cpu_pressure"] is None else f"{100 * h['cpu_pressure']:6.1f} %"
        print(f"  {i + 1:6d}  " + "  ".join(cells) + f"   {probe} ns    {waits}")


def print_soak(soak: dict) -> None:
    """The soak's figures, a line per node and per loop."""
    print(f"  {soak['end_reason']}; position RMS {soak['rms_pos_error_m']} m")
    for name, r in sorted(soak["rss"].items()):
        if "slope_mb_per_min" in r:
            print(f"  {name:>14}: RSS {r['rss_first_mb']:6.1f} -> {r['rss_last_mb']:6.1f} MB, "
                  f"slope {r['slope_mb_per_min']:+.3f} MB/min ({r['samples']} samples)")
        else:
            print(f"  {name:>14}: too few RSS samples ({r['samples']})")
    for name, lp in soak["loops"].items():
        if lp:
            ratio = lp["last_over_first"]
            print(f"  {name}: p99 {100 * lp['first_p99_frac']:.1f} % of the period in the first "
                  f"minute, {100 * lp['last_p99_frac']:.1f} % in the last "
                  f"({'n/a' if ratio is None else f'{ratio:.2f}x'}; {lp['minutes']} minutes)")
    print_minutes(soak)
    bag = soak["bag"]
    print(f"  bag: {bag['messages']} messages read back" if bag["readable"]
          else f"  bag: NOT readable ({bag['error']})")
    met = targets_met(soak)
    print(f"  targets: RSS slope < {RSS_SLOPE_TARGET_MB_PER_MIN:g} MB/min on every node "
          f"{'met' if met['rss_slope'] else 'NOT met'}; last minute's p99 <= "
          f"{TAIL_GROWTH_TARGET:g}x the first's {'met' if met['loop_tails'] else 'NOT met'}; "
          f"bag {'readable' if met['bag_readable'] else 'NOT readable'}")
