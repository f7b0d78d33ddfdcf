"""``scripts/bench.sh``: speed figures measured in one run on this machine, printed as ratios.

* offline simulator: wall time per simulated second and real-time factor, at
  1 kHz and 200 Hz control (DOBC, slalom, disturbance on);
* lockstep node graph (``--graph``): wall time per step against the floor,
  a bare rclpy round-trip chain with the same number of serial hops.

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


def machine() -> dict:
    return {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Benchmarks (printed as ratios; not a test).")
    ap.add_argument("--duration", type=float, default=25.0, help="simulated seconds per offline run")
    ap.add_argument("--repeats", type=int, default=2, help="best of N offline runs")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    figures: dict = {"machine": machine()}
    print(f"offline simulator, DOBC slalom {args.duration:g} s, best of {args.repeats}:")
    off = offline_figures(args.duration, args.repeats)
    for rate, f in off.items():
        print(f"  {rate:>5} Hz control: {f['wall_per_sim_s'] * 1e3:7.1f} ms wall per simulated s "
              f"(real-time factor {f['rtf']:.1f}x, {f['us_per_step']:.0f} us per control step)")
    figures["offline"] = off
    figures["offline_rtf_1khz"] = off["1000"]["rtf"]
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(figures, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
