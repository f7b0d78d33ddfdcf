"""``python -m heli_control.tools.study``: runs the paper studies (seeds, ablation, rates) and
prints their tables."""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import os
from pathlib import Path
import sys

from heli_control.sim.process_memory import retain_freed_memory
from heli_control.sim.studies import jobs_for, markdown, run_job


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description="Run the studies of docs/paper-study.md (parallel, one process per core).")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--what", default="seeds,ablation,rates",
                    help="comma list of: seeds, ablation, rates")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)
    jobs = jobs_for(set(args.what.split(",")))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    with ProcessPoolExecutor(args.workers, initializer=retain_freed_memory) as pool:
        for i, (name, m) in enumerate(pool.map(run_job, jobs), 1):
            results[name] = m
            print(f"[{i}/{len(jobs)}] {name}: {m['end_reason']}", file=sys.stderr, flush=True)
    (out / "study.json").write_text(json.dumps(results, indent=1) + "\n")
    (out / "study.md").write_text(markdown(results))
    print(markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
