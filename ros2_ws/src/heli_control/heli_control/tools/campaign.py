"""``scripts/campaign.sh``: the Monte Carlo campaign command line (runs
:func:`heli_control.campaigns.runner.run_campaign`)."""

from __future__ import annotations

import argparse
import sys

from heli_control.campaigns.executors import LOCAL_SCHEDULER, WORKER_TIMEOUT_S, SchedulerError
from heli_control.campaigns.runner import CampaignResult, run_campaign
from heli_control.sim.campaign import ENGINES, MASS_RANGE, WIND_RANGE
from heli_control.sim.fault_catalogue import FAULTS
from heli_msgs_py.params.param_file import ParameterError


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        description="Monte Carlo campaign of offline runs, vectorised over runs (numpy) or "
                    "compiled, on all cores or Dask.",
        epilog=f"--vary draws: seed = run index (Δ of Section 5); wind scale uniform in "
               f"{list(WIND_RANGE)}; plant mass factor uniform in {list(MASS_RANGE)} "
               f"(controller keeps the nominal model).")
    ap.add_argument("--runs", type=int, required=True,
                    help="number of draws; each is flown by every controller")
    ap.add_argument("--controller", default="dobc,bsmc",
                    help="comma list of: dobc, bsmc (default both)")
    ap.add_argument("--vary", default="seed,wind,mass",
                    help="comma list of: seed, wind, mass ('' for none)")
    ap.add_argument("--out", required=True,
                    help="output directory (results.csv, summary.json, errors.png)")
    ap.add_argument("--duration", type=float, default=25.0,
                    help="simulated seconds per run (default 25)")
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate, Hz (default 1000)")
    ap.add_argument("--workers", type=int, default=None,
                    help="local processes (default: all cores)")
    ap.add_argument("--scheduler", default=None,
                    help=f"Dask distributed scheduler address, e.g. tcp://host:8786, or "
                         f"'{LOCAL_SCHEDULER}': a Dask LocalCluster of --workers processes here")
    ap.add_argument("--worker-timeout", type=float, default=WORKER_TIMEOUT_S, metavar="S",
                    help=f"give up when no worker joined the scheduler within S seconds "
                         f"(default {WORKER_TIMEOUT_S:g})")
    ap.add_argument("--campaign-seed", type=int, default=0,
                    help="seed of the draws of wind and mass")
    ap.add_argument("--engine", choices=ENGINES, default=ENGINES[0],
                    help="compiled (default): the compiled loop run by run; batch: numpy "
                         "across the runs of a chunk (the same numbers, slower)")
    ap.add_argument("--fault", action="append", metavar="NAME[@START[-END]]",
                    help="fly every draw with this fault of the catalogue too "
                         "(heli_sim/physics/fault_catalogue.py; repeatable; 'none': the "
                         f"fault-free runs): {', '.join(FAULTS)}; NAME@START[-END] switches "
                         "it on at START s and off at END s; several entries in one "
                         "--fault, separated by commas, fly together (default: none)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def _report(result: CampaignResult, out: str) -> None:
    """The campaign's last lines: throughput, peak memory, the files, each group's figures."""
    rss = result.peak_rss_mib
    print(f"{result.runs} runs in {result.wall_time_s:.1f} s ({result.runs_per_s:.2f} runs/s; "
          f"peak RSS {rss['main']:.0f} MiB main, {rss['worker']:.0f} MiB largest worker); "
          f"wrote {out}/results.csv, summary.json, errors.png")
    for c, s in result.summary.items():
        r = s["rms_pos_error_m"] or {}
        print(f"  {c.upper()}: {s['completed']}/{s['runs']} completed, {s['diverged']} diverged, "
              f"{s['infeasible']} infeasible; "
              f"position RMS median {r.get('p50', float('nan')):.3f} m, "
              f"p95 {r.get('p95', float('nan')):.3f} m")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        controllers = [c for c in args.controller.split(",") if c]
        vary = [v for v in args.vary.split(",") if v]
        result = run_campaign(args.runs, controllers, vary, args.duration, args.rate,
                              args.workers, args.scheduler, args.out, args.campaign_seed,
                              progress=not args.no_progress, engine=args.engine,
                              worker_timeout_s=args.worker_timeout,
                              faults=args.fault or ("none",))
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SchedulerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    _report(result, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
