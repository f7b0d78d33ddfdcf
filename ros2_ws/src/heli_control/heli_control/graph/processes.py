"""Starting and stopping the node graph's processes: commands, scheduling classes, the DDS
environment."""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from heli_control.control.parameters import CONTROLLER
from heli_control.executables import ENTRY_POINTS
from heli_msgs_py.params.param_file import config_dir, merge_parameter_files

NODES = [("heli_control", "monitor"), ("heli_control", "observer"),
         ("heli_control", "trajectory"), ("heli_control", "controller"), ("heli_sim", "plant")]


#: controller.state_source estimate: the EKF on the sensors, odometry/filtered for the observer
#: and the controller (on the step's critical path then: plant -> estimator -> ...).
ESTIMATOR = ("heli_control", "estimator")


def state_source(parameter_files, given: str | None) -> str:
    """What the observer and the controller fly on, so the launchers know whether to start the
    estimator: ``given`` (``--state-source``, ``state_source:=``), else
    ``controller.state_source`` of the parameter files as the controller node merges them
    (a file with other nodes' sections only sets nothing of the controller's), else the schema's
    default (ParameterError if a file cannot be read)."""
    if given:
        return given
    merged = merge_parameter_files(parameter_files, node_name="controller", missing_ok=True)
    return str(merged.get("controller.state_source",
                          CONTROLLER.defaults()["controller.state_source"]))


VISUALIZATION = ("heli_control", "visualization")   # markers (an odometry subscriber too)


RECORDER = ("heli_control", "recorder")


FOXGLOVE_BRIDGE = ("heli_control", "foxglove_bridge")   # the live view (--foxglove)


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
    if pkg == "heli_control" and exe in ENTRY_POINTS:
        # an install older than the entry point: the same entry, through its module
        return [sys.executable, "-m", "heli_control.executables", exe]
    raise FileNotFoundError(f"executable '{exe}' of package '{pkg}' not found "
                            "(is the workspace installed?)")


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


#: Nodes off the step's critical path (plant -> observer -> controller -> plant) that cannot
#: lose data by lagging: the monitor is flow-controlled (the plant stays within
#: topics.LOCKSTEP_WINDOW steps of it), the trajectory runs a chunk ahead and needs only the
#: newest stamp, the Foxglove bridge only shows the run (a viewer may skip samples). On a 2-core
#: machine they would otherwise take the CPU from the chain whenever an odometry sample wakes
#: them all; niceness 10 gives the chain ~10x their CPU weight. (Not the recorder nor the
#: visualization node: EVERY_SAMPLE, below.)
OFF_CRITICAL_PATH = ("monitor", "trajectory", "foxglove_bridge")


#: Consumers that must see every sample and are not flow-controlled, so must not fall behind
#: the writers' history (LOCKSTEP_QOS keeps 100 samples): with the chain under SCHED_FIFO, a
#: niced recorder gets too little CPU and loses commands of a fast lockstep run, a niced
#: visualization node markers (docs/performance.md, "The measurements behind the code"). They
#: run under SCHED_FIFO too, below the chain: they take what the chain leaves first.
EVERY_SAMPLE = ("recorder", "visualization")


RECORDER_PRIORITY_BELOW_CHAIN = 10


BACKGROUND_NICENESS = 10


#: The step's critical path, run under SCHED_FIFO (--realtime-priority): in realtime it holds
#: the rates; in lockstep the chain does not wait for a core behind the monitor and the
#: trajectory (the figures with and without: docs/performance.md). The estimator is on it when the
#: observer and the controller fly on its estimate.
CRITICAL_PATH = ("plant", "estimator", "observer", "controller")


DEFAULT_RT_PRIORITY = 50


def realtime_priority_allowed(priority: int) -> int:
    """``priority`` if this process may use SCHED_FIFO at it (tried on itself, then undone),
    else 0 (said why)."""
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
        print(f"realtime priority {priority} not permitted ({exc}): plant, observer and "
              f"controller run with normal scheduling, so expect more jitter (grant "
              f"CAP_SYS_NICE or an rtprio limit, or --realtime-priority 0)",
              file=sys.stderr)
        return 0


#: Realtime: SCHED_FIFO levels of the chain relative to --realtime-priority. The plant is the
#: clock the other two follow; on each odometry sample the controller's command is due within
#: the sample, while the observer's estimate is only used at the next one, so when both wake on
#: the same sample with one core free the controller goes first. (Lockstep: all three equal,
#: each is on the path in turn; an order there made the steps 10-25 % slower.)
REALTIME_PRIORITY_OFFSET = {"plant": 1, "estimator": 0, "controller": 0, "observer": -1}


def fifo_priority(exe: str, mode: str, rt_priority: int) -> int:
    """The SCHED_FIFO priority the launchers give ``exe`` (0: not SCHED_FIFO)."""
    if not rt_priority:
        return 0
    if exe in EVERY_SAMPLE:
        return max(1, rt_priority - RECORDER_PRIORITY_BELOW_CHAIN)
    if exe in CRITICAL_PATH:
        offset = REALTIME_PRIORITY_OFFSET[exe] if mode == "realtime" else 0
        return min(99, max(1, rt_priority + offset))
    return 0


def niced(exe: str, mode: str) -> bool:
    """Whether the launchers nice ``exe`` (BACKGROUND_NICENESS) when it is not SCHED_FIFO."""
    # Realtime: the trajectory's horizon is an input of every command, so only lockstep nices it.
    return exe in OFF_CRITICAL_PATH and not (exe == "trajectory" and mode == "realtime")


def scheduling(exe: str, mode: str, rt_priority: int):
    """The child's preexec_fn: SCHED_FIFO for the critical path (fifo_priority), niceness for
    the background nodes, or None."""
    prio = fifo_priority(exe, mode, rt_priority)
    if prio:
        return lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    if niced(exe, mode):
        return lambda: os.nice(BACKGROUND_NICENESS)
    return None


def keep_dds_local(env=os.environ) -> None:
    """DDS on loopback and shared memory only: the Fast DDS profile
    heli_msgs_py/config/fastdds_localhost.xml.

    Unless ``HELI_SIL_MULTI_HOST=1`` (then no profile of ours, discovery range as set, default
    LOCALHOST). With our profile the range is SYSTEM_DEFAULT: under LOCALHOST, rmw_fastrtps
    adds a UDP transport of its own that binds every interface. A profile of someone else's is
    kept, with the range as set.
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
    # sender thread, a context switch per message (what it costs the bare 3-hop floor:
    # docs/performance.md). A value already set is kept.
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")
