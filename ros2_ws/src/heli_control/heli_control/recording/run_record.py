"""A run's series and end, rebuilt from samples keyed by stamp: shared by the run monitor and
the bag analyser.

Both see the graph's messages (live, or from a bag) and must produce the same
metrics.json as the offline simulator: same reference, same end conditions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from heli_control.control.trajectories import ReferenceSample
from heli_control.recording.sample_spool import Series
from heli_control.sim.config import RunConfig
from heli_control.sim.run_result import RunResult, end_condition


class NoCompleteSample(ValueError):
    """Nothing to compute metrics from."""


def rebuild_run(cfg: RunConfig, mode: str, x: Series, u: Series, d_true: Series, d_hat: Series,
                plant_final: dict | None, controller_status: dict,
                wall_s: float, interrupted: bool = False, *,
                x_estimate: Series | None = None) -> tuple[RunResult, dict]:
    """The run monitor's series and end conditions, from the samples of each topic by stamp.

    ``interrupted``: the run was stopped (SIGINT, SIGTERM) before the plant reported its end;
    the series goes to its last complete sample, and the end reason says where it stopped.
    ``x_estimate``: the estimator's odometry/filtered of a run flown on the estimate, or None;
    it becomes RunResult.x_estimate at the run's stamps, a NaN row where a stamp has none."""
    stamps = np.intersect1d(np.intersect1d(x.stamps, u.stamps), d_true.stamps)
    if not len(stamps):
        raise NoCompleteSample(
            "no complete sample (odometry + command + true disturbance) recorded")
    arr = {"x": x.at(stamps)[0], "u": u.at(stamps)[0], "d_true": d_true.at(stamps)[0],
           "d_hat": d_hat.at(stamps)[0] if len(d_hat) else np.full((len(stamps), 6), np.nan)}
    if x_estimate is not None:
        arr["x_estimate"] = x_estimate.at(stamps)[0]
    arr["t"] = stamps * 1e-9
    traj, paper = cfg.trajectory(arr["x"][0]), cfg.paper_trajectory()
    dist = cfg.plant_config().disturbance()
    # row k of sample_array is sample(t_k), to the bit (tests/test_trajectories.py)
    arr["ref"] = traj.sample_array(arr["t"])
    end_reason, diverged, count = "completed", False, len(stamps)
    for k, t in enumerate(arr["t"].tolist()):
        ended = end_condition(cfg, t, arr["x"][k], ReferenceSample.from_array(t, arr["ref"][k]),
                              dist)
        if ended is not None:
            (end_reason, diverged), count = ended, k + 1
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
    arr = {k: v[:count] for k, v in arr.items()}
    arr["ref_paper"] = paper.sample_array(arr["t"])
    pf = plant_final or {}
    # What the faults did, as the plant reported it (the offline loop counts the same).
    faults = {"active": pf.get("faults", cfg.faults.active()),
              "odometry_dropped": pf.get("odometry_dropped"),
              "commands_dropped": pf.get("commands_dropped"),
              "commands_clamped": pf.get("commands_clamped"),
              "rejected_commands": pf.get("rejected_commands")}
    result = RunResult(cfg, arr["t"], arr["x"], arr["u"], arr["d_true"], arr["d_hat"], arr["ref"],
                       arr["ref_paper"], np.zeros((len(arr["t"]), 4)), end_reason, diverged,
                       wall_s, fault_counts=faults, engine="graph",
                       fault_events=list(pf.get("fault_events") or []),
                       x_estimate=arr.get("x_estimate"))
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
