"""The floors the graph runs are compared with: the bare rclpy chain and the idle periodic loop.

The round-trip chain (:mod:`heli_control.tools.rclpy_floor`) and the loop
(:mod:`heli_control.tools.jitter_floor`) are scheduled as the graph's nodes are (SCHED_FIFO
where permitted).
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

from heli_control.tools.bench_cpu import CpuSampler
from heli_control.tools.bench_measure_graph import ros_env

#: Which node's scheduling each realtime loop's floor gets (graph.processes.scheduling).
LOOP_EXECUTABLES = {"plant_loop": "plant", "controller_loop": "controller"}
FLOOR_DURATION_S = 5.0


def floor_figures(steps: int, warmup: int, workdir: Path, timeout_s: float = 30.0) -> dict:
    """The bare rclpy round-trip chain (heli_control.tools.rclpy_floor): wall and CPU time per
    step."""
    from heli_control.graph.processes import (
        DEFAULT_RT_PRIORITY,
        realtime_priority_allowed,
        scheduling,
        stop_all,
    )
    env = ros_env(83)
    # The same scheduling as the graph's chain (plant, observer, controller: SCHED_FIFO where
    # permitted), so the ratio compares like with like.
    prio = realtime_priority_allowed(DEFAULT_RT_PRIORITY)
    out = workdir / "floor"
    out.mkdir(parents=True, exist_ok=True)
    result = out / "result.json"
    result.unlink(missing_ok=True)
    base = [sys.executable, "-m", "heli_control.tools.rclpy_floor", "--role"]
    procs: dict[str, subprocess.Popen] = {}
    # A copy taken in one step (the sampler's thread reads while this one starts the roles).
    sampler = CpuSampler(lambda: {n: p.pid for n, p in list(procs.items())})
    sampler.start()
    try:
        for role, more in (("observer", []), ("controller", []),
                           ("plant", ["--steps", str(steps), "--warmup", str(warmup),
                                      "--result", str(result), "--timeout", f"{timeout_s:g}"])):
            log = open(out / f"{role}.log", "w")
            procs[role] = subprocess.Popen([*base, role, *more], env=env, stdout=log,
                                           stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                           start_new_session=True,
                                           preexec_fn=scheduling(role, "lockstep", prio))
        try:
            code = procs["plant"].wait(timeout=timeout_s + 60.0 + steps * 0.05)
        except subprocess.TimeoutExpired:
            code = None
    finally:
        sampler.stop()
        stop_all(procs, grace_s=3.0)
    if code != 0 or not result.exists():
        raise RuntimeError(f"floor chain failed (plant role exit code {code}); see {out}")
    r = json.loads(result.read_text())
    cpu_rate = sampler.rates(*r["window_time_s"])
    return {"steps": r["steps"], "warmup": r["warmup"], "wall_s": r["wall_s"],
            "step_us": r["step_us"],
            "cpu_us_per_step": {n: v * r["step_us"] for n, v in cpu_rate.items()},
            "sched_fifo_priority": prio}


def jitter_floor_figures(rates_hz: dict[str, float],
                         duration_s: float = FLOOR_DURATION_S) -> dict:
    """Per realtime loop, the period statistics of an idle PeriodicLoop at its nominal rate,
    in a process scheduled as the loop's node is (SCHED_FIFO where permitted)."""
    from heli_control.graph.processes import (
        DEFAULT_RT_PRIORITY,
        realtime_priority_allowed,
        scheduling,
    )
    prio = realtime_priority_allowed(DEFAULT_RT_PRIORITY)
    out = {}
    for name, rate_hz in rates_hz.items():
        cmd = [sys.executable, "-m", "heli_control.tools.jitter_floor",
               "--rate-hz", f"{rate_hz:g}", "--duration", f"{duration_s:g}"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=duration_s * 3 + 30,
                           preexec_fn=scheduling(LOOP_EXECUTABLES[name], "realtime", prio))
        if r.returncode != 0:
            raise RuntimeError(f"jitter floor at {rate_hz:g} Hz: {r.stderr.strip()}")
        out[name] = {**json.loads(r.stdout), "sched_fifo_priority": prio}
    return out
