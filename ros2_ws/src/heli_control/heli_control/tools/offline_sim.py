"""``scripts/run_sil.sh --mode offline``: one closed-loop run in one process.

Writes ``DIR/metrics.json`` and ``DIR/timeseries.npz``. Parameters come from
the packages' YAML files (``--params-file`` adds more, later ones win); the
command-line options override them. The options are run_sil.sh's, every mode's
(:mod:`heli_control.sim.run_options`); run directly, this tool runs offline and
refuses the node graph's modes and options.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
import sys

from heli_control.graph.processes import DEFAULT_RT_PRIORITY
from heli_control.sim import run_options
from heli_control.sim.config import RunConfig, default_parameter_files
from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import fault_parameters
from heli_control.sim.run_files import write_outputs
from heli_msgs_py.params.param_file import ParameterError


def build_parser() -> run_options.RunArgumentParser:
    """run_sil.sh's parser (every mode's options); run directly, this tool runs offline."""
    return run_options.build_parser(default_mode="offline",
                                    realtime_priority_default=DEFAULT_RT_PRIORITY)


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The packages' parameter files, then ``--params-file``, then the options given."""
    overrides = {}
    for attr, key in (("controller", "controller"), ("variant", "variant"),
                      ("discretization", "discretization"), ("state_source", "state_source"),
                      ("scenario", "scenario"), ("seed", "seed"), ("duration", "duration_s"),
                      ("control_rate_hz", "control_rate_hz"),
                      ("integration_step", "integration_step_s")):
        v = getattr(args, attr)
        if v is not None:
            overrides[key] = v
    if args.no_disturbance:
        overrides["disturbance_enabled"] = False
    cfg = RunConfig.from_files([*default_parameter_files(), *args.params_file], **overrides)
    if args.fault:      # the catalogue's faults.* over the files', as the node graph takes them
        cfg = cfg.with_(faults=replace(cfg.faults, **{
            k: tuple(v) if isinstance(v, list) else v
            for k, v in fault_parameters(args.fault).items()}))
    return cfg


def main(argv: list[str] | None = None) -> int:
    args = run_options.parse_args(build_parser(), argv, run_options.OFFLINE_MODES)
    try:
        cfg = config_from_args(args)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or run_options.default_out("offline", cfg.controller, cfg.seed))
    tty = sys.stderr.isatty()

    def show_progress(t: float) -> None:
        if tty:
            print(f"\r  simulated {t:6.1f} / {cfg.duration_s:.1f} s", end="", file=sys.stderr,
                  flush=True)
        elif round(t) % 5 == 0:
            print(f"  simulated {t:6.1f} / {cfg.duration_s:.1f} s", file=sys.stderr, flush=True)

    progress = None if args.quiet else show_progress
    active = cfg.faults.active()
    print(f"offline run: {cfg.controller} ({cfg.variant}), {cfg.scenario}, seed {cfg.seed}, "
          f"{cfg.control_rate_hz:g} Hz, disturbance {'on' if cfg.disturbance_enabled else 'off'}"
          + (f", faults: {', '.join(active)}" if active else ""), file=sys.stderr)
    result = simulate(cfg, progress=progress, engine=args.engine)
    if progress and sys.stderr.isatty():
        print(file=sys.stderr)
    m = write_outputs(result, out)
    rms = m["rms_pos_error_m"]
    print(f"{m['end_reason']}; t_end {m['t_end_s']:.2f} s; position RMS "
          f"{'n/a' if rms is None else f'{rms:.4f} m'}; "
          f"real-time factor {m['real_time_factor']:.1f} "
          f"({result.engine} loop)", file=sys.stderr)
    print(f"wrote {out / 'metrics.json'} and {out / 'timeseries.npz'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
