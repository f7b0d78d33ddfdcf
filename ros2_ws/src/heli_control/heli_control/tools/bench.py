"""``scripts/bench.sh``: speed figures measured in one run on this machine, printed as ratios.

* lockstep: the full node graph (``heli_control.tools.launch_sil --mode
  lockstep``, no recorder, no analysis) flying the slalom at the default rates;
  wall time per control step from the monitor's first to last odometry
  (start-up excluded), next to the *floor*: the same three serial hops per step
  (plant → observer → controller → plant) as a bare rclpy chain
  (heli_control.tools.rclpy_floor) with the same message types, QoS and
  executor and no computation; their ratio; and each node's CPU time per step
  (/proc/<pid>/stat), which says where the rest goes;
* offline simulator: wall time per simulated second and real-time factor, at
  1 kHz and 200 Hz control (DOBC, slalom, disturbance on);
* sensors (unless ``--no-sensor-comparison``): in each lockstep round the graph flies twice
  between the same two floors, with the plant's sensors on (the default) and with every sensor
  off (a ``--params-file`` setting ``sensors.<name>.enabled`` false), so both ratios to the
  floor, their ratio and the plant's CPU per step come from one round; offline, the real-time
  factor of what ``scripts/run_sil.sh --mode offline`` does (the flight and ``write_outputs``,
  whose timeseries.npz holds the ``sensor_*`` columns) with the sensors on and off, and the
  Python loop flying on the EKF's estimate (``state_source`` estimate) against the truth;
* realtime: the graph at its default rates (200 Hz control, 1 kHz plant); CPU use
  per node (share of one core) and the loop period-error percentiles the plant
  and the controller report, each next to its *floor*: the same periodic loop
  (heli_control.tools.jitter_floor) at the same rate, with the same scheduling,
  no ROS and no work;
* Monte Carlo throughput (runs per second) of
  :func:`heli_control.campaigns.runner.run_campaign` at N = 1, 1000, 10 000 runs (DOBC
  slalom, seed/wind/mass varied, all cores).

The graphs are measured in rounds (``--rounds``): floor, graph, floor, graph, ..., floor, each
graph run against the mean of the floor runs just before and after it, and the round with the
median ratio is reported (every round is kept in the JSON). With the sensor comparison a
lockstep round flies the graph twice between its floors, sensors on and off, each first in turn;
the sensors' figures are those of the round with the median on / off ratio. The machine is
shared: another tenant's load changes what a step costs within minutes without showing in the
load average, so each round also prints a host probe (a fixed pure-Python loop's time per
iteration).

Every ROS process runs on loopback only
(:func:`heli_control.graph.processes.keep_dds_local`) on a ROS_DOMAIN_ID of the
bench's own. Not a test: nothing here passes or fails, it prints what it
measured and whether the targets (:mod:`heli_control.tools.bench_targets`) were met.

This module is the command line; the parts are measured in
:mod:`heli_control.tools.bench_parts`.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import platform
import sys
import tempfile

from heli_control.tools.bench_measure_floors import FLOOR_DURATION_S
from heli_control.tools.bench_measure_offline import COMPILED_REPEATS, FAULT_CAMPAIGN_FAULT
from heli_control.tools.bench_parts import measure, measure_soak
from heli_control.tools.host_probe import host_line, host_state


def machine() -> dict:
    return {"python": platform.python_version(), "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            **host_state()}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="scripts/bench.sh",
        description="Benchmarks (printed as ratios; not a test). Default run: about 10 minutes "
                    "on 2 idle cores (3 rounds of each graph, then the 10 000-run campaign), more "
                    "with the sensor comparison (--no-sensor-comparison skips it); "
                    "shorter: --lockstep-duration 5 --campaign-sizes 1,100 --duration 5 "
                    "--rounds 1 --repeats 1.")
    ap.add_argument("--duration", type=float, default=25.0,
                    help="simulated seconds per offline run")
    ap.add_argument("--rounds", type=int, default=3,
                    help="rounds of the lockstep graph and of the realtime graph, each run "
                         "between two runs of its floor; the median round is reported")
    ap.add_argument("--repeats", type=int, default=2,
                    help="best of N: offline Python runs; compiled offline runs: best of at "
                         f"least {COMPILED_REPEATS}")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    ap.add_argument("--campaign-sizes", default="1,1000,10000",
                    help="Monte Carlo N values ('' to skip)")
    ap.add_argument("--campaign-duration", type=float, default=25.0,
                    help="simulated seconds per campaign run")
    ap.add_argument("--fault-campaign", type=int, default=1000, metavar="N",
                    help=f"runs of the campaign flown with and without {FAULT_CAMPAIGN_FAULT} "
                         "(--vary seed,wind), their rates compared (0 to skip)")
    ap.add_argument("--lockstep-duration", type=float, default=25.0,
                    help="simulated seconds of the lockstep graph run (1 kHz: 1000 steps per s; "
                         "0 to skip)")
    ap.add_argument("--floor-steps", type=int, default=5000,
                    help="timed round trips of the rclpy floor (0 to skip)")
    ap.add_argument("--floor-warmup", type=int, default=500,
                    help="untimed round trips before them")
    ap.add_argument("--realtime-duration", type=float, default=10.0,
                    help="seconds of the realtime graph run (0 to skip)")
    ap.add_argument("--jitter-floor-duration", type=float, default=FLOOR_DURATION_S,
                    help="seconds of each realtime loop's floor (the idle loop)")
    ap.add_argument("--keep-cpus-awake", action="store_true",
                    help="during the realtime rounds (floors and graphs), one busy process per "
                         "CPU at the lowest priority (SCHED_IDLE), so no CPU halts when idle: "
                         "on a virtual machine, a halted CPU's wake-up is what the idle loop's "
                         "floor is made of (burns the machine's idle time; off by default)")
    ap.add_argument("--soak", type=float, default=0.0, metavar="SECONDS",
                    help="instead of the figures above: fly the realtime graph (hover, "
                         "recorded) this long and report each node's RSS slope, each loop's "
                         "p99 in its first and last minute and whether the bag reads back "
                         "(heli_control.tools.soak; 1800 for the documented 30-minute soak)")
    ap.add_argument("--no-sensor-comparison", dest="sensor_comparison", action="store_false",
                    help="do not measure what the sensors cost: without it, each lockstep "
                         "round also flies the graph with every sensor off (between the same "
                         "floors: graph / floor with the sensors on and off, on / off, the "
                         "plant's CPU per step in each), and the offline part times the run "
                         "with its outputs (flight + write_outputs, as run_sil.sh --mode "
                         "offline) with the sensors on and off and the Python loop flying on "
                         "the EKF's estimate against the truth")
    ap.add_argument("--skip-offline", action="store_true",
                    help="do not measure the offline simulator")
    ap.add_argument("--workdir", metavar="DIR",
                    help="where the runs and their logs go (default: a temporary directory, "
                         "removed at the end)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for name in ("duration", "campaign_duration", "lockstep_duration", "realtime_duration",
                 "jitter_floor_duration", "soak"):
        if getattr(args, name) < 0:
            print(f"error: --{name.replace('_', '-')} must be >= 0", file=sys.stderr)
            return 2
    if args.rounds < 1 or args.repeats < 1 or args.floor_steps < 0 or args.floor_warmup < 0:
        print("error: --rounds and --repeats must be >= 1, --floor-steps and --floor-warmup "
              ">= 0", file=sys.stderr)
        return 2
    figures: dict = {"machine": machine()}
    print(f"machine: {figures['machine']['cpus']} cores, {host_line(figures['machine'])} at "
          "start (shared with other jobs: timings are noisy, read the ratios)")
    with tempfile.TemporaryDirectory(prefix="heli_bench_") as tmp:
        workdir = Path(args.workdir).resolve() if args.workdir else Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        code = (measure_soak(args.soak, workdir, figures) if args.soak > 0
                else measure(args, workdir, figures))
    end = host_state()
    figures["machine"]["load_average_end"] = end["load_average"]
    figures["machine"]["probe_ns_per_iteration_end"] = end["probe_ns_per_iteration"]
    print(f"machine at the end: {host_line(end)}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(figures, fh, indent=2)
        print(f"wrote {args.json}")
    return code


if __name__ == "__main__":
    sys.exit(main())
