"""``scripts/run_sil.sh --mode lockstep|realtime``: the node graph as separate processes.

Starts plant, observer, trajectory, controller and the run monitor (and, flying on the
estimate, by ``--state-source estimate`` or a parameter file's ``controller.state_source``,
the estimator unless ``--no-estimator``), each in its own process group:
with ``ros2 run <pkg> <exe>`` when a ROS install providing the packages is
sourced, else with the executables installed beside this
Python. Waits for the monitor to write DIR/metrics.json, then stops every
process (SIGINT, then SIGTERM, then SIGKILL, per process group); Ctrl-C does
the same. Logs go to DIR/logs/<node>.log.

Unless ``--no-record``, the recorder (heli_control.nodes.recorder) records every
topic to the bag DIR/bag (the plant waits for it as a fifth odometry
subscriber); it is stopped last, with SIGINT, so it finishes the bag. Unless
``--no-analysis``, the bag is then analysed (heli_control.recording.analysis) into
DIR/analysis: report.md, figures and metrics recomputed from the bag.

With ``--foxglove [PORT]``, the Foxglove bridge (heli_control.nodes.foxglove_bridge) starts
first, on ws://127.0.0.1:PORT; the launcher prints ``Foxglove: ws://...`` once it listens. The
run never waits for it, and goes on without it if it cannot start (e.g. the port is in use).

The options are run_sil.sh's, every mode's (:mod:`heli_control.sim.run_options`);
this tool refuses ``--mode offline`` and the offline tool's options.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import yaml

from heli_control.graph.processes import (
    DEFAULT_RT_PRIORITY,
    ESTIMATOR,
    FOXGLOVE_BRIDGE,
    NODES,
    RECORDER,
    VISUALIZATION,
    keep_dds_local,
    node_command,
    realtime_priority_allowed,
    ros2_available,
    scheduling,
    state_source,
    stop_all,
)
from heli_control.sim import run_options
from heli_control.sim.fault_catalogue import fault_parameters
from heli_msgs_py.params.param_file import ParameterError, config_dir
from heli_msgs_py.params.stack_files import REALTIME_FILE
from heli_msgs_py.runtime import early_stops, exit_status


def build_parser() -> run_options.RunArgumentParser:
    """run_sil.sh's parser (every mode's options); this tool runs lockstep and realtime."""
    return run_options.build_parser(realtime_priority_default=DEFAULT_RT_PRIORITY)


def overrides_from(args) -> dict:
    o: dict = {}
    if args.controller:
        o["controller_type"] = args.controller
    controller = {k: v for k, v in (("variant", args.variant),
                                    ("discretization", args.discretization),
                                    ("state_source", getattr(args, "state_source", None)))
                  if v}
    if controller:
        o["controller"] = controller
    if args.scenario:
        o["reference"] = {"scenario": args.scenario}
    dist = {}
    if args.seed is not None:
        dist["seed"] = args.seed
    if args.no_disturbance:
        dist["enabled"] = False
    if dist:
        o["disturbance"] = dist
    if getattr(args, "fault", None):
        o["faults"] = fault_parameters(args.fault)
    timing: dict = {"mode": args.mode, "expected_subscribers": odometry_subscribers(args),
                    "wait_for_monitor": True}
    if getattr(args, "wait_for_viewer", False):
        timing["expected_subscribers"] += 1   # the bridge, once a viewer subscribes odometry
    if args.duration is not None:
        timing["duration_s"] = float(args.duration)
    if args.control_rate_hz is not None:
        timing["control_rate_hz"] = float(args.control_rate_hz)
    o["timing"] = timing
    # The nodes compute on their inputs' stamps; their clocks follow /clock only if asked.
    o["use_sim_time"] = bool(getattr(args, "use_sim_time", False))
    return {"/**": {"ros__parameters": o}}


def flies_on_estimate(args) -> bool:
    """``--state-source estimate`` (or, once :func:`main` has read them, the parameter files'
    ``controller.state_source``): the estimator node runs, the observer and the controller fly
    on its odometry/filtered."""
    return getattr(args, "state_source", None) == "estimate"


def estimator_wanted(args) -> bool:
    """The stack's estimator node runs: flying on the estimate, unless ``--no-estimator``
    (another stack's estimator publishes odometry/filtered)."""
    return flies_on_estimate(args) and not getattr(args, "no_estimator", False)


def odometry_subscribers(args) -> int:
    """The nodes that subscribe the plant's odometry (timing.expected_subscribers, before a
    Foxglove viewer): observer, trajectory, controller and monitor, or with the estimate
    trajectory, monitor and the estimator if it runs (another stack's is not waited for); the
    recorder and the visualization node when they run."""
    count = 4 if not flies_on_estimate(args) else 2 + int(estimator_wanted(args))
    return count + int(not getattr(args, "no_record", False)) + int(visualization_wanted(args))


def default_out(args) -> str:
    """The output directory when --out is not given."""
    return run_options.default_out(args.mode, args.controller, args.seed)


def visualization_wanted(args) -> bool:
    """Realtime: unless --no-visualization. Lockstep: only with --visualization."""
    if getattr(args, "no_visualization", False):
        return False
    return getattr(args, "visualization", False) or args.mode == "realtime"


def foxglove_news(proc: subprocess.Popen, log: Path) -> str | None:
    """The line to print about the Foxglove bridge once it listens (its URL) or has exited
    (why), else None."""
    text = log.read_text(errors="replace") if log.exists() else ""
    listening = re.search(r"Foxglove: (ws://\S+)", text)
    if listening:
        return f"Foxglove: {listening.group(1)}"
    if proc.poll() is None:
        return None
    tail = " ".join(text.strip().splitlines()[-1:])
    return (f"foxglove_bridge exited (code {proc.returncode}): {tail}; the run goes on "
            "without the live view")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = run_options.parse_args(parser, argv, run_options.GRAPH_MODES)
    if args.wait_for_viewer and args.foxglove is None:
        parser.error("argument --wait-for-viewer: only with --foxglove")
    try:   # a parameter file's controller.state_source starts the estimator too
        args.state_source = state_source(args.params_file, getattr(args, "state_source", None))
    except ParameterError as exc:
        parser.error(f"argument --params-file: {exc}")
    if getattr(args, "no_estimator", False) and not flies_on_estimate(args):
        parser.error("argument --no-estimator: only when flying on the estimate "
                     "(--state-source estimate, or controller.state_source in a --params-file)")
    if args.mode == "realtime" and args.control_rate_hz is None:
        args.control_rate_hz = run_options.REALTIME_CONTROL_RATE_HZ
    keep_dds_local()  # for the child processes, as scripts/_env.sh does
    out = Path(args.out or default_out(args)).resolve()
    ros_args = _prepare_run(args, out)
    timeout = args.timeout or run_options.wall_timeout_s(args.mode, args.duration)
    stops = _Stops()
    old = {s: signal.signal(s, stops.on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    # a Ctrl-C while the launcher was still importing (its entry point recorded it)
    stops.interrupted = bool(early_stops.RECEIVED)
    how = "ros2 run" if ros2_available() else "installed executables"
    print(f"{args.mode} run ({how}), ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, "
          f"logs in {out / 'logs'}", file=sys.stderr)
    code = 1
    procs: dict[str, subprocess.Popen] = {}
    try:
        _start_nodes(args, out, ros_args, procs)
        code = _watch(procs, args, out, timeout, stops)
    finally:
        _stop_nodes(procs, out)
        for s, h in old.items():
            signal.signal(s, h)
    code = _report_metrics(out, code)
    if "recorder" in procs:
        code = _after_recording(procs["recorder"].returncode, out / "bag", out, args, code)
    return code


class _Stops:
    """Whether a SIGINT or SIGTERM reached the launcher (its handler only records it)."""

    def __init__(self) -> None:
        self.interrupted = False

    def on_signal(self, signum, frame) -> None:
        self.interrupted = True


def _prepare_run(args, out: Path) -> list[str]:
    """The output folder made ready (logs, no stale metrics, the run's own parameter file);
    the ``--ros-args`` every node is started with."""
    (out / "logs").mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").unlink(missing_ok=True)
    overrides = out / "run_params.yaml"
    overrides.write_text(yaml.safe_dump(overrides_from(args), sort_keys=False))
    files = [str(Path(f).resolve()) for f in args.params_file]
    if args.mode == "realtime":
        package, name = REALTIME_FILE
        files.insert(0, str(config_dir(package) / name))
    ros_args = ["--ros-args"]
    for f in [*files, str(overrides)]:
        ros_args += ["--params-file", f]
    if args.namespace:
        # /clock is absolute by ROS design: give each vehicle its own.
        ros_args += ["-r", f"__ns:={args.namespace}",
                     "-r", f"/clock:={args.namespace.rstrip('/')}/clock"]
    return ros_args


def _start_nodes(args, out: Path, ros_args: list[str], procs: dict) -> None:
    """Start the run's nodes into ``procs`` (so that those started are stopped if one fails to
    start), each in its own session with its scheduling; pids.json and commands.json."""
    nodes = NODES if args.no_record else [*NODES[:-1], RECORDER, NODES[-1]]
    if estimator_wanted(args):
        nodes = [ESTIMATOR, *nodes]
    if visualization_wanted(args):
        nodes = [VISUALIZATION, *nodes]
    if args.foxglove is not None:  # first: listening before the flight starts
        nodes = [FOXGLOVE_BRIDGE, *nodes]
    rt_priority = realtime_priority_allowed(args.realtime_priority)
    for pkg, exe in nodes:
        cmd = node_command(pkg, exe) + ros_args
        if exe == "monitor":
            cmd += ["-p", f"output_dir:={out}"]
        if exe == "recorder":
            cmd += ["-p", f"bag_path:={out / 'bag'}", "-p", "overwrite:=true"]
        if exe == "foxglove_bridge":
            cmd += ["-p", f"port:={args.foxglove}"]
        log = open(out / "logs" / f"{exe}.log", "w")
        procs[exe] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, start_new_session=True,
                                      preexec_fn=scheduling(exe, args.mode, rt_priority))
    (out / "pids.json").write_text(json.dumps({n: p.pid for n, p in procs.items()}))
    # How each node was started: restart one by hand (or from a test) exactly as it was.
    (out / "commands.json").write_text(json.dumps({n: p.args for n, p in procs.items()},
                                                  indent=1))


#: Nodes whose early exit the watch reports or handles itself.
_WATCHED_APART = ("monitor", "plant", "recorder", "visualization", "foxglove_bridge")


def _watch(procs: dict, args, out: Path, timeout: float, stops: _Stops) -> int:
    """Wait for the run to end (the monitor exits), reporting what happens meanwhile; the exit
    code (the monitor's, or the launcher's own for a timeout, a recorder that could not start
    or an interruption)."""
    code, t0, last = 1, time.monotonic(), -1
    recorder_reported, foxglove_reported = False, args.foxglove is None
    while not stops.interrupted:
        mon, plant = procs["monitor"].poll(), procs["plant"].poll()
        if mon is not None:
            code = mon
            break
        dead = [n for n, p in procs.items() if n not in _WATCHED_APART and p.poll() is not None]
        if not foxglove_reported:
            news = foxglove_news(procs["foxglove_bridge"], out / "logs" / "foxglove_bridge.log")
            if news:
                print(news, file=sys.stderr)
                foxglove_reported = True
        recorder_done = "recorder" in procs and procs["recorder"].poll() is not None
        if recorder_done and not recorder_reported:
            recorder_reported = True
            # 2: it could not start recording (e.g. an unwritable bag path)
            if procs["recorder"].returncode == exit_status.BAD_ARGUMENTS:
                tail = (out / "logs" / "recorder.log").read_text().strip().splitlines()[-1:]
                print(f"recorder failed at start: {' '.join(tail)}; stopping the run "
                      f"(--no-record runs without it)", file=sys.stderr)
                code = exit_status.BAD_ARGUMENTS
                break
            print(f"recorder exited early (code {procs['recorder'].returncode}): the run goes "
                  f"on unrecorded; see {out / 'logs' / 'recorder.log'}", file=sys.stderr)
        if dead and args.mode == "lockstep" and plant is None:
            print(f"node(s) {', '.join(dead)} exited early; see {out / 'logs'}",
                  file=sys.stderr)
        if time.monotonic() - t0 > timeout:
            print(f"run exceeded {timeout:.0f} s of wall time: stopping", file=sys.stderr)
            code = exit_status.WALL_TIMEOUT
            break
        elapsed = int(time.monotonic() - t0)
        if elapsed != last and elapsed % 5 == 0:
            print(f"  running... {elapsed} s", file=sys.stderr)
            last = elapsed
        time.sleep(0.05)
    if stops.interrupted:
        print("interrupted: stopping all nodes", file=sys.stderr)
        code = exit_status.INTERRUPTED
    return code


def _stop_nodes(procs: dict, out: Path) -> None:
    """Stop every node, the recorder and the monitor last: on SIGINT the recorder takes what is
    still queued and finishes the bag, the monitor writes what was flown. exit_codes.json."""
    last = ("recorder", "monitor")
    stop_all({n: p for n, p in procs.items() if n not in last})
    stop_all({n: p for n, p in procs.items() if n in last}, grace_s=15.0)
    exits = {n: p.returncode for n, p in procs.items()}
    (out / "exit_codes.json").write_text(json.dumps(exits, indent=1))
    failed = {n: c for n, c in exits.items() if c}
    if failed:
        print("node exit codes: " + ", ".join(f"{n} {c}" for n, c in failed.items())
              + f" (logs in {out / 'logs'})", file=sys.stderr)


def _report_metrics(out: Path, code: int) -> int:
    """Print the run's end and RMS from metrics.json; the exit code (1 if there is none)."""
    metrics = out / "metrics.json"
    if not metrics.exists():
        print(f"no metrics written; see {out / 'logs'}", file=sys.stderr)
        return code or 1
    m = json.loads(metrics.read_text())
    rms = m.get("rms_pos_error_m")
    print(f"{m['end_reason']}; position RMS {'n/a' if rms is None else f'{rms:.4f} m'}; "
          f"wall {m['wall_time_s']:.1f} s", file=sys.stderr)
    print(f"wrote {metrics} and {out / 'timeseries.npz'}", file=sys.stderr)
    return code


def _after_recording(rec_code, bag: Path, out: Path, args, code: int) -> int:
    """Say where the bag is; analyse it (unless --no-analysis). The exit code."""
    if rec_code == exit_status.BAD_ARGUMENTS:  # never started recording: already said
        return code or 2
    if rec_code != 0 or not (bag / "metadata.yaml").exists():
        print(f"the recording is incomplete (recorder exit code {rec_code}); "
              f"'heli_bag repair {bag}' recovers it; see {out / 'logs' / 'recorder.log'}",
              file=sys.stderr)
        return code or 1
    print(f"bag: {bag}", file=sys.stderr)
    # not asked for, or interrupted (Ctrl-C): no analysis
    if args.no_analysis or code == exit_status.INTERRUPTED:
        return code
    from heli_control.recording import analysis
    try:
        res = analysis.analyze([bag], out / "analysis")
    except Exception as exc:  # the run itself is done: report, don't hide it
        print(f"analysis of {bag} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return code or 1
    print(f"report: {res.report}", file=sys.stderr)
    print(f"figures: {', '.join(str(f) for f in res.figures)}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
