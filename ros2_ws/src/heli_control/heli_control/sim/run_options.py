"""The options of one run, defined once for scripts/run_sil.sh, the offline tool and the launcher.

``scripts/run_sil.sh --mode offline`` hands its arguments to ``heli_control.tools.offline_sim``,
the other modes to ``heli_control.tools.launch_sil``; both parse them with
:func:`build_parser`, so every mode, choice, default and allowed range is written here
once, and ``run_sil.sh --help`` prints them all. The defaults shown are the parameter
files' (through RunConfig, TimingConfig and PlantConfig); an option left out leaves the
files' value. The numeric ranges are those the parameter checks apply
(:attr:`RunConfig.RANGES`). A value out of range, or an option of another mode, is an
argparse error: one line naming the argument and what is allowed, exit code 2, before
anything starts.
"""

from __future__ import annotations

import argparse
import inspect
from typing import Any, Sequence

from heli_control.control.parameters import DISCRETIZATIONS, STATE_SOURCES
from heli_control.sim.config import CONTROLLERS, SCENARIOS, VARIANTS, RunConfig
from heli_control.sim.engines import ENGINES, simulate
from heli_control.sim.fault_catalogue import FAULTS
from heli_msgs_py.params.ranges import POSITIVE, Range
from heli_msgs_py.params.timing import MODES as GRAPH_MODES
from heli_msgs_py.params.timing import REALTIME, TimingConfig
from heli_sim.physics.fault_catalogue import parse_schedule
from heli_sim.physics.plant_config import PlantConfig

#: offline: one process, no DDS; lockstep, realtime: the ROS 2 node graph (timing.mode).
MODES = ("offline", *GRAPH_MODES)
OFFLINE_MODES = ("offline",)
#: run_sil.sh's mode when none is given: timing.yaml's timing.mode.
DEFAULT_MODE = TimingConfig.mode
DEFAULT_ENGINE = inspect.signature(simulate).parameters["engine"].default
#: The control rate realtime runs at unless told (realtime.yaml's timing.control_rate_hz).
REALTIME_CONTROL_RATE_HZ = REALTIME["timing.control_rate_hz"]
FAULT_NAMES = tuple(name for name in FAULTS if name != "none")
#: SCHED_FIFO priorities (0: normal scheduling).
REALTIME_PRIORITY_RANGE = Range(0, 99, integer=True)
#: --foxglove: the port of the bridge's WebSocket server given alone (the foxglove_bridge
#: node's default ``port`` parameter), and the ports allowed (0: any free port).
FOXGLOVE_PORT = 8765
PORT_RANGE = Range(0, 65535, integer=True)

#: Wall-clock limit of a node-graph run when --timeout is not given: the base (start-up,
#: discovery) plus the mode's factor times the simulated duration.
TIMEOUT_BASE_S = 60.0
TIMEOUT_PER_SIMULATED_S = {"lockstep": 20.0, "realtime": 2.0}

_MODE_HELP = ("offline: one process, no DDS (the same numbers as lockstep); lockstep: the ROS 2 "
              "node graph, one process per node, stepping in lockstep (deterministic); realtime: "
              "the same nodes on wall-clock timers")
_SCENARIO_HELP = ("slalom: eq. (95) of Section 5; hover: hold reference.hover_point_m; step: "
                  "reference.size_m north; circle, figure8: radius/half-width reference.size_m, "
                  "period reference.period_s; waypoints: the mission in reference.waypoints_file; "
                  "external: hold the start until a setpoint arrives (command/pose, ...)")


class RunArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``run_sil.sh: error: ...``, exit code 2).

    It knows which options belong to which modes (:meth:`add_mode_option`).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        #: dest -> (option string, modes it applies to, its value when not given)
        self.mode_options: dict[str, tuple[str, tuple[str, ...], Any]] = {}

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (--help lists the options)\n")

    def add_mode_option(self, group, flag: str, modes: tuple[str, ...], default: Any = None,
                        **kwargs: Any) -> None:
        """An option of ``modes`` only: given with another mode, it is an error."""
        action = group.add_argument(flag, default=False if kwargs.get("action") else None,
                                    **kwargs)
        self.mode_options[action.dest] = (flag, modes, default)


def number(allowed: Range):
    """An argparse ``type``: an int (``allowed.integer``) or float within ``allowed``."""
    def parse(text: str):
        try:
            value = int(text) if allowed.integer else float(text)
        except ValueError:
            kind = "an integer" if allowed.integer else "a number"
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
        why = allowed.problem(value)
        if why:
            raise argparse.ArgumentTypeError(f"{text} is out of range: {why}")
        return value
    parse.__name__ = "integer" if allowed.integer else "number"
    parse.range = allowed
    return parse


def _range_words(allowed: Range) -> str:
    return "an integer " + allowed.describe() if allowed.integer else allowed.describe()


def build_parser(default_mode: str = DEFAULT_MODE, realtime_priority_default: int = 0,
                 prog: str = "run_sil.sh") -> RunArgumentParser:
    """The parser of every option of every mode.

    ``default_mode``: the mode when ``--mode`` is not given (the offline simulator's own
    entry point runs offline); ``realtime_priority_default``: SCHED_FIFO priority of the
    node graph's critical path (heli_control.graph.processes.DEFAULT_RT_PRIORITY).
    """
    p = RunArgumentParser(
        prog=prog, allow_abbrev=False, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run one software-in-the-loop simulation of the helicopter stack\n"
                    "(the paper's NED/FRD frames, SI units). Parameters come from the\n"
                    "packages' YAML files (timing.yaml, helicopter.yaml, faults.yaml,\n"
                    "controller.yaml; --params-file adds more, later ones win); the\n"
                    "options given override them.",
        epilog="offline:            python -m heli_control.tools.offline_sim\n"
               "                    (one process, no DDS)\n"
               "lockstep, realtime: python -m heli_control.tools.launch_sil\n"
               "                    (plant, observer, trajectory, controller, monitor\n"
               "                    processes)\n"
               "Every mode writes DIR/metrics.json and DIR/timeseries.npz.")
    _add_common_options(p, default_mode)
    _add_offline_options(p)
    _add_graph_options(p, realtime_priority_default)
    return p


def _add_common_options(p: RunArgumentParser, default_mode: str) -> None:
    """The options of every mode: what to fly, for how long, from which parameters, where."""
    ranges = RunConfig.RANGES
    p.add_argument("--mode", choices=MODES, default=default_mode,
                   help=f"{_MODE_HELP} (default: {default_mode})")
    p.add_argument("--controller", choices=CONTROLLERS,
                   help="dobc: the paper's disturbance-observer-based controller; bsmc: the "
                        f"sliding-mode baseline (default: {RunConfig.controller})")
    p.add_argument("--variant", choices=VARIANTS,
                   help="paper: the equations exactly as written; corrected: with controller."
                        f"yaml's corrections.* (default: {RunConfig.variant})")
    p.add_argument("--state-source", choices=STATE_SOURCES,
                   help="what the observer and the controller fly on: truth (the plant's "
                        "odometry) or estimate (the EKF's, from the sensors; offline on the "
                        "Python loop, lockstep and realtime with the estimator node) "
                        f"(default: {RunConfig.state_source}, or a --params-file's "
                        "controller.state_source)")
    p.add_argument("--discretization", choices=DISCRETIZATIONS,
                   help="explicit: forward Euler; implicit: backward Euler in the signs of the "
                        "super-twisting laws, observers and differentiators (no numerical "
                        f"chattering) (default: {RunConfig.discretization})")
    p.add_argument("--scenario", choices=SCENARIOS,
                   help=f"reference trajectory. {_SCENARIO_HELP} (default: {RunConfig.scenario})")
    p.add_argument("--seed", type=number(ranges["seed"]), metavar="N",
                   help="seed of the model uncertainty Delta of the disturbance, "
                        f"{_range_words(ranges['seed'])} (default: {RunConfig.seed})")
    p.add_argument("--duration", type=number(ranges["duration_s"]), metavar="S",
                   help=f"simulated seconds, {_range_words(ranges['duration_s'])} "
                        f"(default: {RunConfig.duration_s:g})")
    p.add_argument("--control-rate-hz", type=number(ranges["control_rate_hz"]), metavar="HZ",
                   help="observer and controller rate, "
                        f"{_range_words(ranges['control_rate_hz'])} (default: "
                        f"{RunConfig.control_rate_hz:g}; realtime: {REALTIME_CONTROL_RATE_HZ:g}, "
                        "realtime.yaml)")
    p.add_argument("--no-disturbance", action="store_true",
                   help="switch the disturbance d = Delta x + d_wind off")
    p.add_argument("--fault", action="append", type=fault_entry, metavar="NAME[@START[-END]]",
                   help="inject a fault of the catalogue (heli_sim/physics/fault_catalogue.py, "
                        f"repeatable): {', '.join(FAULT_NAMES)}. NAME: for the whole run "
                        "(a gust or a stuck actuator at its own times); NAME@START[-END]: "
                        "switched on at START s and off at END s (open-ended without END), "
                        "recorded as fault events; any faults.* parameter can also be set "
                        "with --params-file (default: none)")
    p.add_argument("--params-file", action="append", default=[], metavar="YAML",
                   help="extra ROS parameter file applied over the packages' defaults, for "
                        "every node (repeatable)")
    p.add_argument("--out", metavar="DIR",
                   help="output directory (default: runs/<mode>-<controller>-seed<N>)")


def fault_entry(text: str) -> str:
    """``--fault``'s type: a catalogue entry NAME[@START[-END]], refused with the reason."""
    try:
        parse_schedule(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _add_offline_options(p: RunArgumentParser) -> None:
    """The options of --mode offline."""
    offline = p.add_argument_group("--mode offline only")
    p.add_mode_option(offline, "--engine", OFFLINE_MODES, DEFAULT_ENGINE, choices=ENGINES,
                      help="compiled: the loop compiled with numba (the same numbers to the last "
                           "bit, many times faster; its first run on a machine compiles it, "
                           "cached in ~/.cache/heli_sil/kernels); python: the loop in Python; "
                           "auto: compiled "
                           f"(default: {DEFAULT_ENGINE})")
    step = RunConfig.RANGES["integration_step_s"]
    p.add_mode_option(offline, "--integration-step", OFFLINE_MODES, type=number(step),
                      metavar="S", help=f"RK4 step of the plant, s, {_range_words(step)} "
                                        f"(default: {PlantConfig.integration_step_s:g})")
    p.add_mode_option(offline, "--quiet", OFFLINE_MODES, action="store_true",
                      help="no progress on stderr")


def _add_graph_options(p: RunArgumentParser, realtime_priority_default: int) -> None:
    """The options of the node graph, --mode lockstep and realtime."""
    graph = p.add_argument_group("--mode lockstep|realtime only")
    p.add_mode_option(graph, "--namespace", GRAPH_MODES, "", metavar="NS",
                      help="ROS namespace of the vehicle, e.g. /heli1 (default: none)")
    per_s = ", ".join(f"{k:g} ({m})" for m, k in TIMEOUT_PER_SIMULATED_S.items())
    p.add_mode_option(graph, "--timeout", GRAPH_MODES, type=number(POSITIVE), metavar="S",
                      help=f"wall-clock limit of the whole run, s, {POSITIVE.describe()} "
                           f"(default: {TIMEOUT_BASE_S:g} + k x duration, k: {per_s})")
    p.add_mode_option(graph, "--no-record", GRAPH_MODES, action="store_true",
                      help="do not record the run to DIR/bag (MCAP)")
    p.add_mode_option(graph, "--no-analysis", GRAPH_MODES, action="store_true",
                      help="do not analyse the bag into DIR/analysis")
    p.add_mode_option(graph, "--no-estimator", GRAPH_MODES, action="store_true",
                      help="flying on the estimate, do not start the stack's estimator node: "
                           "another stack's estimator publishes odometry/filtered (one per "
                           "control period; in lockstep one per sample, stamped with it; "
                           "docs/integration.md, \"Flying on another stack's estimator\")")
    p.add_mode_option(graph, "--no-visualization", GRAPH_MODES, action="store_true",
                      help="do not start the visualization node (markers on "
                           "visualization/markers); realtime starts it by default")
    p.add_mode_option(graph, "--visualization", GRAPH_MODES, action="store_true",
                      help="start the visualization node in lockstep too (off by default there: "
                           "markers are for watching a run live, and its two subscriptions add "
                           "two receptions to every lockstep step)")
    p.add_mode_option(graph, "--use-sim-time", ("lockstep",), action="store_true",
                      help="lockstep: every node's ROS clock follows the plant's /clock "
                           "(use_sim_time), so their diagnostics are stamped in simulated "
                           "time. Off by default: the nodes compute on their inputs' stamps, "
                           "not on their clocks, and /clock costs each node one message per "
                           "step; the plant publishes it while anyone subscribes")
    p.add_mode_option(graph, "--foxglove", GRAPH_MODES, nargs="?", const=FOXGLOVE_PORT,
                      type=number(PORT_RANGE), metavar="PORT",
                      help="start the Foxglove bridge (heli_control foxglove_bridge): every topic "
                           "live on ws://127.0.0.1:PORT, this machine only (Foxglove: Open "
                           "connection, Foxglove WebSocket; layout docs/foxglove/); PORT "
                           f"{_range_words(PORT_RANGE)}, {FOXGLOVE_PORT} if not given, 0: any "
                           "free port (default: off)")
    p.add_mode_option(graph, "--wait-for-viewer", ("lockstep",), action="store_true",
                      help="with --foxglove: the flight starts once a Foxglove client has "
                           "subscribed to odometry, so the viewer sees it from its first sample "
                           "(without one the plant gives up after timing.lockstep_timeout_s)")
    rt = REALTIME_PRIORITY_RANGE
    p.add_mode_option(graph, "--realtime-priority", GRAPH_MODES, realtime_priority_default,
                      type=number(rt), metavar="N",
                      help="run plant, observer and controller (the step's chain) under "
                           f"SCHED_FIFO priority N, {rt.describe()} (all their threads, DDS ones "
                           "included; the plant N+1), as `chrt -f N ros2 run ...` would, in both "
                           "modes; 0: normal scheduling. Needs CAP_SYS_NICE or an rtprio limit; "
                           "without it the run goes on with normal scheduling (and says so) "
                           f"(default: {realtime_priority_default})")


def parse_args(parser: RunArgumentParser, argv: Sequence[str] | None,
               tool_modes: Sequence[str]) -> argparse.Namespace:
    """Parse ``argv``; refuse a mode this tool does not run and options of another mode.

    Options of the other modes left out get their defaults.
    """
    args = parser.parse_args(argv)
    if args.mode not in tool_modes:
        how = "runs in one process" if args.mode == "offline" else "starts the node graph"
        parser.error(f"argument --mode: {args.mode} {how}: use scripts/run_sil.sh "
                     f"--mode {args.mode}")
    for dest, (flag, modes, default) in parser.mode_options.items():
        value = getattr(args, dest)
        if value is not None and value is not False and args.mode not in modes:
            parser.error(f"argument {flag}: only with --mode {'|'.join(modes)}")
        if value is None:
            setattr(args, dest, default)
    return args


def default_out(mode: str, controller: str | None, seed: int | None) -> str:
    """``runs/<mode>-<controller>-seed<N>``; the defaults for what is not given."""
    controller = RunConfig.controller if controller is None else controller
    seed = RunConfig.seed if seed is None else seed
    return f"runs/{mode}-{controller}-seed{seed}"


def wall_timeout_s(mode: str, duration_s: float | None) -> float:
    """The default ``--timeout`` of a node-graph run of ``duration_s`` simulated seconds."""
    duration_s = RunConfig.duration_s if duration_s is None else duration_s
    return TIMEOUT_BASE_S + TIMEOUT_PER_SIMULATED_S[mode] * duration_s
