"""``scripts/bench.sh``: speed figures measured in one run on this machine, printed as ratios.

* offline simulator: wall time per simulated second and real-time factor, at
  1 kHz and 200 Hz control (DOBC, slalom, disturbance on);
* Monte Carlo throughput (runs per second) of :func:`heli_control.campaign.run_campaign`
  at N = 1, 100, 1000 runs (DOBC slalom, seed/wind/mass varied, all cores);
* not measured yet (keys present, value null): the lockstep node graph against
  a bare rclpy round-trip floor, and realtime CPU per node / loop jitter.

Not a test: nothing here passes or fails, it prints what it measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

from heli_control.closed_loop import simulate
from heli_control.config import RunConfig


def offline_figures(duration_s: float, repeats: int) -> dict:
    out = {}
    for rate in (1000.0, 200.0):
        walls = []
        for _ in range(repeats):
            cfg = RunConfig.from_files(seed=0, duration_s=duration_s, control_rate_hz=rate)
            t0 = time.perf_counter()
            res = simulate(cfg)
            walls.append(time.perf_counter() - t0)
        wall = min(walls)
        sim = float(res.t[-1])
        out[f"{rate:g}"] = {"sim_s": sim, "wall_s": wall, "wall_per_sim_s": wall / sim, "rtf": sim / wall,
                            "steps": len(res.t), "us_per_step": 1e6 * wall / len(res.t)}
    return out


def campaign_figures(sizes: list[int], duration_s: float) -> dict:
    from heli_control.campaign import run_campaign
    out = {}
    for n in sizes:
        t0 = time.perf_counter()
        table = run_campaign(n, ["dobc"], ["seed", "wind", "mass"], duration_s=duration_s, progress=False)
        wall = time.perf_counter() - t0
        out[str(n)] = {"runs": len(table), "wall_s": wall, "runs_per_s": len(table) / wall,
                       "completed": sum(r["end_reason"] == "completed" for r in table)}
    return out


def machine() -> dict:
    return {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Benchmarks (printed as ratios; not a test).")
    ap.add_argument("--duration", type=float, default=25.0, help="simulated seconds per offline run")
    ap.add_argument("--repeats", type=int, default=2, help="best of N offline runs")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    ap.add_argument("--campaign-sizes", default="1,100,1000", help="Monte Carlo N values ('' to skip)")
    ap.add_argument("--campaign-duration", type=float, default=25.0, help="simulated seconds per campaign run")
    args = ap.parse_args(argv)
    figures: dict = {"machine": machine()}
    print(f"offline simulator, DOBC slalom {args.duration:g} s, best of {args.repeats}:")
    off = offline_figures(args.duration, args.repeats)
    for rate, f in off.items():
        print(f"  {rate:>5} Hz control: {f['wall_per_sim_s'] * 1e3:7.1f} ms wall per simulated s "
              f"(real-time factor {f['rtf']:.1f}x, {f['us_per_step']:.0f} us per control step)")
    figures["offline"] = off
    figures["offline_rtf_1khz"] = off["1000"]["rtf"]
    sizes = [int(v) for v in args.campaign_sizes.split(",") if v]
    if sizes:
        print(f"Monte Carlo campaign, DOBC slalom {args.campaign_duration:g} s at 1 kHz, "
              f"{os.cpu_count()} cores, vectorised batches:")
        camp = campaign_figures(sizes, args.campaign_duration)
        for n, f in camp.items():
            print(f"  N = {n:>5}: {f['wall_s']:7.1f} s wall, {f['runs_per_s']:7.2f} runs/s "
                  f"({f['runs_per_s'] / camp[str(sizes[0])]['runs_per_s']:.1f}x the N = {sizes[0]} rate)")
        figures["campaign"] = camp
        figures["campaign_runs_per_s"] = {n: f["runs_per_s"] for n, f in camp.items()}
    # Not measured by this version (see README, Performance): kept as null so consumers see the gap.
    for key in ("lockstep_rtf", "lockstep_step_us", "floor_step_us", "lockstep_over_floor",
                "realtime_jitter_p99_frac"):
        figures.setdefault(key, None)
    print("  lockstep graph vs rclpy floor, realtime CPU/jitter: not measured by this version")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(figures, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
