"""``scripts/run_sil.sh --mode lockstep|realtime``: the node graph as separate processes.

Starts plant, observer, trajectory, controller and the run monitor, each in its
own process group: with ``ros2 run <pkg> <exe>`` when a ROS install providing
the packages is sourced, else with the executables installed beside this
Python. Waits for the monitor to write DIR/metrics.json, then stops every
process (SIGINT, then SIGTERM, then SIGKILL, per process group); Ctrl-C does
the same. Logs go to DIR/logs/<node>.log.

Unless ``--no-record``, the recorder (heli_control.recorder_node) records every
topic to the bag DIR/bag (the plant waits for it as a fifth odometry
subscriber); it is stopped last, with SIGINT, so it finishes the bag. Unless
``--no-analysis``, the bag is then analysed (heli_control.analysis) into
DIR/analysis: report.md, figures and metrics recomputed from the bag.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

from heli_control.fault_study import FAULTS
from heli_control.config import CONTROLLERS, SCENARIOS, VARIANTS
from heli_msgs_py.param_file import config_dir

NODES = [("heli_control", "monitor"), ("heli_control", "observer"), ("heli_control", "trajectory"),
         ("heli_control", "controller"), ("heli_sim", "plant")]
VISUALIZATION = ("heli_control", "visualization")   # issue 7: markers (an odometry subscriber too)
RECORDER = ("heli_control", "recorder")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="run_sil.sh --mode lockstep|realtime",
                                description="Fly one scenario with the ROS 2 node graph (separate processes).")
    p.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    p.add_argument("--controller", choices=CONTROLLERS)
    p.add_argument("--variant", choices=VARIANTS)
    p.add_argument("--scenario", choices=SCENARIOS)
    p.add_argument("--seed", type=int)
    p.add_argument("--duration", type=float)
    p.add_argument("--control-rate-hz", type=float, help="default 1000 (lockstep), 200 (realtime)")
    p.add_argument("--no-disturbance", action="store_true")
    p.add_argument("--params-file", action="append", default=[], metavar="YAML",
                   help="extra ROS parameter file(s) for every node")
    p.add_argument("--fault", choices=[f for f in FAULTS if f != "none"], metavar="NAME",
                   help="inject one fault of the catalogue (heli_control/fault_study.py): "
                        + ", ".join(f for f in FAULTS if f != "none")
                        + "; any faults.* parameter can also be set with --params-file")
    p.add_argument("--namespace", default="", help="ROS namespace of the vehicle, e.g. /heli1")
    p.add_argument("--timeout", type=float, default=None, help="wall-clock limit for the whole run (s)")
    p.add_argument("--out", metavar="DIR", help="output directory (default runs/<mode>-<controller>-seed<N>)")
    p.add_argument("--no-record", action="store_true", help="do not record the run to DIR/bag")
    p.add_argument("--no-analysis", action="store_true", help="do not analyse the bag into DIR/analysis")
    p.add_argument("--no-visualization", action="store_true",
                   help="do not start the visualization node (markers on visualization/markers); "
                        "realtime starts it by default")
    p.add_argument("--realtime-priority", type=int, default=DEFAULT_RT_PRIORITY, metavar="N",
                   help="run plant, observer and controller (the step's chain) under SCHED_FIFO priority N (1-99; "
                        "all their threads, DDS ones included; the plant N+1), as `chrt -f N ros2 run ...` would, "
                        "in both modes; 0: normal scheduling. Needs CAP_SYS_NICE or an rtprio limit; without it the "
                        f"run goes on with normal scheduling (and says so). Default {DEFAULT_RT_PRIORITY}")
    p.add_argument("--visualization", action="store_true",
                   help="start the visualization node in lockstep too (off by default there: markers are for "
                        "watching a run live, and its two subscriptions cost every lockstep step ~0.45 ms of CPU)")
    return p


def overrides_from(args) -> dict:
    o: dict = {}
    if args.controller:
        o["controller_type"] = args.controller
    if args.variant:
        o["controller"] = {"variant": args.variant}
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
        o["faults"] = dict(FAULTS[args.fault][0])
    # observer, trajectory, controller, monitor (+ the recorder, which subscribes odometry last)
    recording = not getattr(args, "no_record", False)
    timing: dict = {"mode": args.mode, "expected_subscribers": 5 if recording else 4, "wait_for_monitor": True}
    if visualization_wanted(args):
        timing["expected_subscribers"] += 1   # the visualization node
    if args.duration is not None:
        timing["duration_s"] = float(args.duration)
    if args.control_rate_hz is not None:
        timing["control_rate_hz"] = float(args.control_rate_hz)
    o["timing"] = timing
    o["use_sim_time"] = args.mode == "lockstep"
    return {"/**": {"ros__parameters": o}}


def default_out(args) -> str:
    return f"runs/{args.mode}-{args.controller or 'dobc'}-seed{args.seed if args.seed is not None else 0}"


def ros2_available() -> bool:
    """``ros2 run`` works only where a ROS install providing our packages is sourced."""
    if shutil.which("ros2") is None:
        return False
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    return any((Path(p) / "share" / "heli_sim" / "package.xml").exists() for p in prefixes if p)


def node_command(pkg: str, exe: str) -> list[str]:
    if ros2_available():
        return ["ros2", "run", pkg, exe]
    for candidate in (Path(sys.prefix) / "bin" / exe, Path(sys.prefix) / "lib" / pkg / exe):
        if candidate.exists():
            return [str(candidate)]
    found = shutil.which(exe)
    if found:
        return [found]
    raise FileNotFoundError(f"executable '{exe}' of package '{pkg}' not found (is the workspace installed?)")


def stop_all(procs: dict[str, subprocess.Popen], grace_s: float = 5.0) -> None:
    """SIGINT each process group, then SIGTERM, then SIGKILL: no orphans."""
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 1.0)):
        alive = [p for p in procs.values() if p.poll() is None]
        if not alive:
            return
        for p in alive:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and any(p.poll() is None for p in alive):
            time.sleep(0.05)


#: Nodes off the step's critical path (plant -> observer -> controller -> plant) that cannot lose data by
#: lagging: the monitor is flow-controlled (the plant stays within topics.LOCKSTEP_WINDOW steps of it), the
#: trajectory runs a chunk ahead and needs only the newest stamp. On a 2-core machine they would otherwise
#: take the CPU from the chain whenever an odometry sample wakes them all; niceness 10 gives the chain ~10x
#: their CPU weight. (Not the recorder nor the visualization node: EVERY_SAMPLE, below.)
OFF_CRITICAL_PATH = ("monitor", "trajectory")
#: Consumers that must see every sample and are not flow-controlled, so must not fall behind the writers'
#: history (LOCKSTEP_QOS keeps 100 samples): with the chain under SCHED_FIFO, a niced recorder got too little
#: CPU and lost 3 % of a fast lockstep run's commands, the visualization node 7 % of its markers (measured).
#: They run under SCHED_FIFO too, below the chain: they take what the chain leaves first.
EVERY_SAMPLE = ("recorder", "visualization")
RECORDER_PRIORITY_BELOW_CHAIN = 10
BACKGROUND_NICENESS = 10


#: The step's critical path, run under SCHED_FIFO (--realtime-priority): in realtime it holds the rates
#: (p99 period error 116 % -> 33 % of the plant's, before the other changes); in lockstep the chain no
#: longer waits for a core behind the monitor and the trajectory (1760 -> 1141 us per step, measured).
CRITICAL_PATH = ("plant", "observer", "controller")
DEFAULT_RT_PRIORITY = 50


def realtime_priority_allowed(priority: int) -> int:
    """``priority`` if this process may use SCHED_FIFO at it (tried on itself, then undone), else 0 (said why)."""
    if priority <= 0:
        return 0
    if not 1 <= priority <= 99:
        raise SystemExit(f"error: --realtime-priority must be 0 or 1-99, got {priority}")
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        os.sched_setscheduler(0, before[0], before[1])
        return priority
    except (OSError, AttributeError) as exc:
        print(f"realtime priority {priority} not permitted ({exc}): plant, observer and controller run with normal "
              f"scheduling, so expect more jitter (grant CAP_SYS_NICE or an rtprio limit, or --realtime-priority 0)",
              file=sys.stderr)
        return 0


def scheduling(exe: str, mode: str, rt_priority: int):
    """The child's preexec_fn: SCHED_FIFO for the critical path, niceness for the background nodes."""
    if rt_priority and exe in EVERY_SAMPLE:
        prio = max(1, rt_priority - RECORDER_PRIORITY_BELOW_CHAIN)
        return lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    if rt_priority and exe in CRITICAL_PATH:
        # Realtime: the plant one level above, it is the clock the other two follow. Lockstep: all three
        # equal, each is on the path in turn.
        prio = min(99, rt_priority + 1) if exe == "plant" and mode == "realtime" else rt_priority
        return lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    # Realtime: the trajectory's horizon is an input of every command, so only lockstep nices it.
    if exe in OFF_CRITICAL_PATH and not (exe == "trajectory" and mode == "realtime"):
        return lambda: os.nice(BACKGROUND_NICENESS)
    return None


def visualization_wanted(args) -> bool:
    """Realtime: unless --no-visualization. Lockstep: only with --visualization."""
    if getattr(args, "no_visualization", False):
        return False
    return getattr(args, "visualization", False) or args.mode == "realtime"


def keep_dds_local(env=os.environ) -> None:
    """DDS on loopback and shared memory only: the Fast DDS profile heli_msgs_py/config/fastdds_localhost.xml.

    Unless ``HELI_SIL_MULTI_HOST=1`` (then no profile of ours, discovery range as set, default LOCALHOST).
    With our profile the range is SYSTEM_DEFAULT: under LOCALHOST, rmw_fastrtps adds a UDP transport of its
    own that binds every interface. A profile of someone else's is kept, with the range as before.
    """
    profile = config_dir("heli_msgs_py") / "fastdds_localhost.xml"
    var = "FASTRTPS_DEFAULT_PROFILES_FILE"  # what Fast DDS 2.x reads
    ours = env.get(var) and Path(env[var]).resolve() == profile.resolve()
    if env.get("HELI_SIL_MULTI_HOST") == "1":
        if ours:  # inherited from a shell that sourced _env.sh
            del env[var]
            if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "SYSTEM_DEFAULT":
                env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    elif ours or (var not in env and profile.is_file()):
        env[var] = str(profile)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    # Publish in the caller's thread: rmw_fastrtps' asynchronous default hands every sample to a
    # sender thread (a context switch per message). Measured with the bare 3-hop floor: 823 -> 664 us
    # per round trip, CPU per hop 300 -> 240 us. A value already set is kept.
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.mode == "realtime" and args.control_rate_hz is None:
        args.control_rate_hz = 200.0
    keep_dds_local()  # for the child processes, as scripts/_env.sh does
    out = Path(args.out or default_out(args)).resolve()
    (out / "logs").mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").unlink(missing_ok=True)
    overrides = out / "run_params.yaml"
    overrides.write_text(yaml.safe_dump(overrides_from(args), sort_keys=False))
    files = [str(Path(f).resolve()) for f in args.params_file]
    if args.mode == "realtime":
        files.insert(0, str(config_dir("heli_msgs_py") / "realtime.yaml"))
    ros_args = ["--ros-args"]
    for f in [*files, str(overrides)]:
        ros_args += ["--params-file", f]
    if args.namespace:
        # /clock is absolute by ROS design: give each vehicle its own.
        ros_args += ["-r", f"__ns:={args.namespace}", "-r", f"/clock:={args.namespace.rstrip('/')}/clock"]
    duration = args.duration if args.duration is not None else 25.0
    timeout = args.timeout or (60.0 + (20.0 if args.mode == "lockstep" else 2.0) * duration)
    procs: dict[str, subprocess.Popen] = {}
    interrupted = False

    def on_signal(signum, frame):
        nonlocal interrupted
        interrupted = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    how = "ros2 run" if ros2_available() else "installed executables"
    print(f"{args.mode} run ({how}), ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, logs in {out / 'logs'}",
          file=sys.stderr)
    code = 1
    bag = out / "bag"
    nodes = NODES if args.no_record else [*NODES[:-1], RECORDER, NODES[-1]]
    if visualization_wanted(args):
        nodes = [VISUALIZATION, *nodes]
    recorder_reported = False
    rt_priority = realtime_priority_allowed(args.realtime_priority)
    try:
        for pkg, exe in nodes:
            cmd = node_command(pkg, exe) + ros_args
            if exe == "monitor":
                cmd += ["-p", f"output_dir:={out}"]
            if exe == "recorder":
                cmd += ["-p", f"bag_path:={bag}", "-p", "overwrite:=true"]
            log = open(out / "logs" / f"{exe}.log", "w")
            procs[exe] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                          start_new_session=True, preexec_fn=scheduling(exe, args.mode, rt_priority))
        (out / "pids.json").write_text(json.dumps({n: p.pid for n, p in procs.items()}))
        # How each node was started: restart one by hand (or from a test) exactly as it was.
        (out / "commands.json").write_text(json.dumps({n: p.args for n, p in procs.items()}, indent=1))
        t0 = time.monotonic()
        last = -1
        while not interrupted:
            mon, plant = procs["monitor"].poll(), procs["plant"].poll()
            if mon is not None:
                code = mon
                break
            dead = [n for n, p in procs.items()
                    if n not in ("monitor", "plant", "recorder", "visualization") and p.poll() is not None]
            if "recorder" in procs and procs["recorder"].poll() is not None and not recorder_reported:
                recorder_reported = True
                if procs["recorder"].returncode == 2:  # could not start recording (e.g. unwritable bag path)
                    tail = (out / "logs" / "recorder.log").read_text().strip().splitlines()[-1:]
                    print(f"recorder failed at start: {' '.join(tail)}; stopping the run "
                          f"(--no-record runs without it)", file=sys.stderr)
                    code = 2
                    break
                print(f"recorder exited early (code {procs['recorder'].returncode}): the run goes on unrecorded; "
                      f"see {out / 'logs' / 'recorder.log'}", file=sys.stderr)
            if dead and args.mode == "lockstep" and plant is None:
                print(f"node(s) {', '.join(dead)} exited early; see {out / 'logs'}", file=sys.stderr)
            if time.monotonic() - t0 > timeout:
                print(f"run exceeded {timeout:.0f} s of wall time: stopping", file=sys.stderr)
                code = 124
                break
            elapsed = int(time.monotonic() - t0)
            if elapsed != last and elapsed % 5 == 0:
                print(f"  running... {elapsed} s", file=sys.stderr)
                last = elapsed
            time.sleep(0.05)
        if interrupted:
            print("interrupted: stopping all nodes", file=sys.stderr)
            code = 130
    finally:
        # The recorder last: on SIGINT it takes what is still queued and finishes the bag.
        stop_all({n: p for n, p in procs.items() if n != "recorder"})
        stop_all({n: p for n, p in procs.items() if n == "recorder"}, grace_s=15.0)
        for s, h in old.items():
            signal.signal(s, h)
    metrics = out / "metrics.json"
    if metrics.exists():
        m = json.loads(metrics.read_text())
        rms = m.get("rms_pos_error_m")
        print(f"{m['end_reason']}; position RMS {'n/a' if rms is None else f'{rms:.4f} m'}; "
              f"wall {m['wall_time_s']:.1f} s", file=sys.stderr)
        print(f"wrote {metrics} and {out / 'timeseries.npz'}", file=sys.stderr)
    else:
        print(f"no metrics written; see {out / 'logs'}", file=sys.stderr)
        code = code or 1
    if "recorder" in procs:
        code = _after_recording(procs["recorder"].returncode, bag, out, args, code)
    return code


def _after_recording(rec_code, bag: Path, out: Path, args, code: int) -> int:
    """Say where the bag is; analyse it (unless --no-analysis). The exit code."""
    if rec_code == 2:  # never started recording: already said
        return code or 2
    if rec_code != 0 or not (bag / "metadata.yaml").exists():
        print(f"the recording is incomplete (recorder exit code {rec_code}); "
              f"'heli_bag repair {bag}' recovers it; see {out / 'logs' / 'recorder.log'}", file=sys.stderr)
        return code or 1
    print(f"bag: {bag}", file=sys.stderr)
    if args.no_analysis or code == 130:  # not asked for, or interrupted (Ctrl-C): no analysis
        return code
    from heli_control import analysis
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
