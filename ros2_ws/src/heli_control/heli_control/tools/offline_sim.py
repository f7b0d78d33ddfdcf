"""``scripts/run_sil.sh --mode offline``: one closed-loop run in one process.

Writes ``DIR/metrics.json`` and ``DIR/timeseries.npz``. Parameters come from
the packages' YAML files (``--params-file`` adds more, later ones win); the
command-line options override them.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from heli_control.sim.config import (
    CONTROLLERS,
    SCENARIOS,
    VARIANTS,
    RunConfig,
    default_parameter_files,
)
from heli_control.sim.engines import ENGINES, simulate
from heli_control.sim.run_files import write_outputs
from heli_msgs_py.params.param_file import ParameterError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="run_sil.sh --mode offline",
        description="Fly one scenario with plant, observer, trajectory and controller in one process "
                    "(paper's NED/FRD frames, SI units). Writes DIR/metrics.json and DIR/timeseries.npz.")
    p.add_argument("--mode", choices=["offline"], default="offline", help="only 'offline' here")
    p.add_argument("--controller", choices=CONTROLLERS, help="dobc (default) or the bsmc baseline")
    p.add_argument("--variant", choices=VARIANTS,
                   help="paper: equations exactly as written; corrected (default): see README")
    p.add_argument("--scenario", choices=SCENARIOS, help="slalom (95) (default) or hover")
    p.add_argument("--seed", type=int, help="seed of the model-uncertainty matrix Delta (default 0)")
    p.add_argument("--duration", type=float, help="simulated seconds (default 25)")
    p.add_argument("--control-rate-hz", type=float, help="observer and controller rate (default 1000)")
    p.add_argument("--integration-step", type=float, help="RK4 step of the plant, s (default 0.001)")
    p.add_argument("--no-disturbance", action="store_true", help="switch d = Delta x + d_wind off")
    p.add_argument("--params-file", action="append", default=[], metavar="YAML",
                   help="extra ROS parameter file(s) applied over the packages' defaults")
    p.add_argument("--out", metavar="DIR", help="output directory (default runs/offline-<controller>-seed<N>)")
    p.add_argument("--engine", choices=ENGINES, default="auto",
                   help="compiled: the loop compiled with numba (the same numbers to the last bit, ~40x faster; "
                        "its first run on a machine compiles it, ~15 s, cached in ~/.cache/heli_sil/kernels); "
                        "python: the loop in Python; auto (default): compiled unless faults or plant actuator "
                        "limits are on")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def config_from_args(args: argparse.Namespace) -> RunConfig:
    overrides = {}
    for attr, key in (("controller", "controller"), ("variant", "variant"), ("scenario", "scenario"),
                      ("seed", "seed"), ("duration", "duration_s"), ("control_rate_hz", "control_rate_hz"),
                      ("integration_step", "integration_step_s")):
        v = getattr(args, attr)
        if v is not None:
            overrides[key] = v
    if args.no_disturbance:
        overrides["disturbance_enabled"] = False
    return RunConfig.from_files([*default_parameter_files(), *args.params_file], **overrides)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or f"runs/offline-{cfg.controller}-seed{cfg.seed}")
    tty = sys.stderr.isatty()

    def show_progress(t: float) -> None:
        if tty:
            print(f"\r  simulated {t:6.1f} / {cfg.duration_s:.1f} s", end="", file=sys.stderr, flush=True)
        elif round(t) % 5 == 0:
            print(f"  simulated {t:6.1f} / {cfg.duration_s:.1f} s", file=sys.stderr, flush=True)

    progress = None if args.quiet else show_progress
    print(f"offline run: {cfg.controller} ({cfg.variant}), {cfg.scenario}, seed {cfg.seed}, "
          f"{cfg.control_rate_hz:g} Hz, disturbance {'on' if cfg.disturbance_enabled else 'off'}",
          file=sys.stderr)
    result = simulate(cfg, progress=progress, engine=args.engine)
    if progress and sys.stderr.isatty():
        print(file=sys.stderr)
    m = write_outputs(result, out)
    rms = m["rms_pos_error_m"]
    print(f"{m['end_reason']}; t_end {m['t_end_s']:.2f} s; position RMS "
          f"{'n/a' if rms is None else f'{rms:.4f} m'}; real-time factor {m['real_time_factor']:.1f} "
          f"({result.engine} loop)", file=sys.stderr)
    print(f"wrote {out / 'metrics.json'} and {out / 'timeseries.npz'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
