"""``scripts/analyze.sh`` / ``heli_analyze``: metrics, figures and a report from bags alone."""

from __future__ import annotations

import argparse
import sys

from heli_control.recording import bag_format
from heli_control.recording.analysis import analyze


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="analyze.sh", description=(
        "Decode bag(s) of runs, recompute the metrics.json keys from the recorded messages, "
        "draw the paper's Figures 3-6 (one curve per bag) and write a Markdown report with "
        "metrics and timing."))
    p.add_argument("bags", nargs="+", metavar="BAG", help="bag directory (rosbag2 MCAP)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--labels", nargs="+",
                   help="curve labels, one per bag (default: controller names)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        res = analyze(args.bags, args.out, args.labels)
    except bag_format.BagError as exc:
        print(f"analyze: error: {exc}", file=sys.stderr)
        return 1
    for r in res.runs:
        rms = r.metrics.get("rms_pos_error_m")
        print(f"{r.label}: {r.metrics['end_reason']}; "
              f"position RMS {'n/a' if rms is None else f'{rms:.4f} m'}; "
              f"{r.metrics['samples_recorded']} samples", file=sys.stderr)
    print(f"report: {res.report}", file=sys.stderr)
    print(f"figures: {', '.join(str(f) for f in res.figures)}", file=sys.stderr)
    print(f"analysis took {res.seconds:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
