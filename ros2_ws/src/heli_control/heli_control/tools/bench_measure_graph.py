"""The node graph flown for the bench (lockstep, realtime): its figures and each node's CPU.

Every ROS process runs on loopback only (:func:`heli_control.graph.processes.keep_dds_local`) on
a ROS_DOMAIN_ID of the bench's own (:func:`ros_env`).
"""

from __future__ import annotations

import os
from pathlib import Path
import time

import yaml

from heli_control.tools.bench_cpu import CpuSampler
from heli_control.tools.soak import fly_graph, pids_of
from heli_sim.physics.sensors import SENSOR_NAMES


def ros_env(offset: int) -> dict:
    """os.environ for the bench's ROS processes: loopback only, a ROS_DOMAIN_ID of the bench's
    own."""
    from heli_control.graph.processes import keep_dds_local
    env = dict(os.environ)
    keep_dds_local(env)
    # 1..100, offset from the shell's (scripts/_env.sh) or the test session's domain, as
    # tests/ros_env.py does
    base = int(os.environ.get("ROS_DOMAIN_ID") or os.getpid() % 100)
    env["ROS_DOMAIN_ID"] = str(1 + (base + offset) % 100)
    return env


def run_graph(mode: str, duration_s: float, workdir: Path, env: dict,
              extra: list[str] | None = None,
              timeout_s: float | None = None,
              name: str | None = None) -> tuple[dict, dict[str, float], float]:
    """Fly the node graph with heli_control.tools.launch_sil; (metrics.json, CPU share per node
    during the run, wall of the run). The run and its launcher's log go to ``workdir / name``
    (``name``: the mode unless given).

    The run's window is the monitor's first to last odometry: it ends when metrics.json is
    written (its mtime) and lasts ``wall_time_s``; CPU is counted inside it only, so start-up is
    excluded.
    """
    name = name or mode
    out = workdir / name
    sampler = CpuSampler(pids_of(out))
    options = ["--mode", mode, "--no-record", "--duration", f"{duration_s:g}", *(extra or [])]
    if timeout_s:
        options += ["--timeout", f"{timeout_s:g}"]
    t0 = time.time()
    m = fly_graph(options, out, env, workdir / f"{name}_launcher.log", [sampler])
    end = (out / "metrics.json").stat().st_mtime
    rates = sampler.rates(end - m["wall_time_s"], end)
    return m, rates, time.time() - t0


def sensors_off_file(workdir: Path) -> Path:
    """A parameter file turning every sensor of the plant off (``sensors.<name>.enabled``
    false), written into ``workdir``: the graph takes it as ``--params-file``, as does the
    offline run (``scripts/run_sil.sh --mode offline --params-file``)."""
    path = workdir / "sensors_off.yaml"
    off = {"sensors": {name: {"enabled": False} for name in SENSOR_NAMES}}
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": off}}, sort_keys=False))
    return path


def lockstep_figures(duration_s: float, workdir: Path, params_files: tuple[Path, ...] = (),
                     name: str = "lockstep") -> dict:
    """The lockstep graph's wall and CPU time per control step, each ``params_files`` given to
    the launcher (``--params-file``, after the stack's files), the run in ``workdir / name``."""
    extra = [a for f in params_files for a in ("--params-file", str(f))]
    m, cpu_rate, total_wall = run_graph("lockstep", duration_s, workdir, ros_env(81), extra,
                                        name=name)
    steps = m["samples_recorded"] - 1   # round trips between the first and the last odometry
    step_us = 1e6 * m["wall_time_s"] / steps
    return {"sim_s": m["sim_time_s"], "wall_s": m["wall_time_s"], "steps": steps,
            "end_reason": m["end_reason"], "control_rate_hz": m["control_rate_hz"],
            "rtf": m["sim_time_s"] / m["wall_time_s"], "step_us": step_us,
            "total_wall_s": total_wall,
            # CPU share of one core x wall per step = CPU time per step, node by node
            "cpu_us_per_step": {n: r * step_us for n, r in cpu_rate.items()}}


def realtime_figures(duration_s: float, workdir: Path) -> dict:
    m, cpu_rate, total_wall = run_graph("realtime", duration_s, workdir, ros_env(85))
    loops = {name: m.get(name) for name in ("plant_loop", "controller_loop")}
    return {"sim_s": m["sim_time_s"], "wall_s": m["wall_time_s"], "end_reason": m["end_reason"],
            "control_rate_hz": m["control_rate_hz"], "total_wall_s": total_wall,
            "cpu_share_per_node": cpu_rate, "loops": loops,
            "odometry_to_command_latency_s": m.get("odometry_to_command_latency_s"),
            "stale_ticks": (m.get("plant_end") or {}).get("stale_ticks")}


def realtime_loop_rates() -> dict[str, float]:
    """The realtime loops' nominal rates (Hz) at the default parameters: the plant's integration
    clock and the control rate (the realtime overrides over the timing defaults)."""
    from heli_msgs_py.params.timing import REALTIME, TimingConfig
    return {"plant_loop": float(REALTIME.get("timing.plant_rate_hz", TimingConfig.plant_rate_hz)),
            "controller_loop": float(REALTIME.get("timing.control_rate_hz",
                                                  TimingConfig.control_rate_hz))}
