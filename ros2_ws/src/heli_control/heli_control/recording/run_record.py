"""A run's series and end, rebuilt from samples keyed by stamp: shared by the run monitor and
the bag analyser.

Both see the graph's messages (live, or from a bag) and must produce the same
metrics.json as the offline simulator: same reference, same end conditions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from heli_control.sim.config import RunConfig
from heli_control.sim.run_result import RunResult, end_condition


class NoCompleteSample(ValueError):
    """Nothing to compute metrics from."""


def rebuild_run(cfg: RunConfig, mode: str, x: dict, u: dict, d_true: dict, d_hat: dict,
                plant_final: dict | None, controller_status: dict,
                wall_s: float, interrupted: bool = False) -> tuple[RunResult, dict]:
    """The run monitor's series and end conditions, from decoded samples keyed by stamp (ns).

    ``interrupted``: the run was stopped (SIGINT, SIGTERM) before the plant reported its end;
    the series goes to its last complete sample, and the end reason says where it stopped."""
    stamps = sorted(s for s in x if s in u and s in d_true)
    if not stamps:
        raise NoCompleteSample(
            "no complete sample (odometry + command + true disturbance) recorded")
    traj, paper = cfg.trajectory(x[stamps[0]]), cfg.paper_trajectory()
    dist = cfg.plant_config().disturbance()
    rows = {k: [] for k in ("t", "x", "u", "d_true", "d_hat", "ref", "ref_paper")}
    end_reason, diverged = "completed", False
    for s in stamps:
        t = s * 1e-9
        ref = traj.sample(t)
        rows["t"].append(t)
        rows["x"].append(x[s])
        rows["u"].append(u[s])
        rows["d_true"].append(d_true[s])
        rows["d_hat"].append(d_hat.get(s, np.full(6, np.nan)))
        rows["ref"].append(ref.as_array())
        rows["ref_paper"].append(paper.sample(t).as_array())
        ended = end_condition(cfg, t, x[s], ref, dist)
        if ended is not None:
            end_reason, diverged = ended
            break
    else:
        state = (plant_final or {}).get("state")
        if state is None and interrupted:
            end_reason = f"interrupted at t = {stamps[-1] * 1e-9:.3f} s"
        elif state == "timeout":
            end_reason, diverged = f"lockstep timeout: {plant_final.get('reason')}", False
        elif state == "lost":
            end_reason, diverged = f"diverged: {plant_final.get('reason')}", True
        elif state == "error":
            end_reason, diverged = f"plant error: {plant_final.get('reason')}", False
    arr = {k: np.asarray(v) for k, v in rows.items()}
    pf = plant_final or {}
    # What the faults did, as the plant reported it (the offline loop counts the same).
    faults = {"active": pf.get("faults", cfg.faults.active()),
              "odometry_dropped": pf.get("odometry_dropped"),
              "commands_dropped": pf.get("commands_dropped"),
              "commands_clamped": pf.get("commands_clamped"),
              "rejected_commands": pf.get("rejected_commands")}
    result = RunResult(cfg, arr["t"], arr["x"], arr["u"], arr["d_true"], arr["d_hat"], arr["ref"],
                       arr["ref_paper"], np.zeros((len(arr["t"]), 4)), end_reason, diverged,
                       wall_s, fault_counts=faults, engine="graph")
    extra: dict[str, Any] = {"samples_recorded": len(stamps), "samples_published": len(x)}
    if mode == "realtime":
        extra["plant_loop"] = pf.get("plant_loop")
        extra["odometry_to_command_latency_s"] = pf.get("odometry_to_command_latency_s")
        extra["controller_loop"] = controller_status.get("loop")
        extra["stale_ticks"] = pf.get("stale_ticks")
        extra["plant_command_state"] = pf.get("command_state")
    extra["plant_end"] = {k: pf.get(k) for k in ("state", "reason", "t_s", "faults",
                                                 "odometry_dropped", "commands_dropped",
                                                 "commands_clamped", "rejected_commands")}
    return result, extra
