"""What a finished run writes: metrics.json (:func:`run_metrics`) and timeseries.npz, the same
for every mode."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from heli_control.sim.fault_windows import fault_windows
from heli_control.sim.metrics import compute_metrics, row_distances
from heli_control.sim.run_result import RunResult
from heli_control.sim.sensor_run import sensor_columns
from heli_control.sim.state_estimate import estimate_errors
from heli_msgs_py.wire.frames import INPUT_NAMES

STATE_COLUMNS = ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")


REF_COLUMNS = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "yaw_rate", "yaw_acc")


def run_metrics(result: RunResult, mode: str = "offline") -> dict:
    """metrics.json content for a finished run; with fault events, ``fault_windows`` too
    (heli_control.sim.fault_windows, on the recorded series)."""
    cfg = result.config
    m = compute_metrics(result.t, result.x, result.u, result.ref, result.ref_paper, result.d_true,
                        result.d_hat if cfg.controller == "dobc" else None,
                        metrics_from_s=cfg.metrics_from_s,
                        chatter_cutoff_hz=cfg.chatter_cutoff_hz,
                        chatter_window_s=cfg.chatter_window_s)
    sim_time = float(result.t[-1]) if len(result.t) else 0.0
    m.update({
        "variant": cfg.variant, "controller": cfg.controller, "mode": mode,
        "scenario": cfg.scenario, "seed": cfg.seed, "control_rate_hz": cfg.control_rate_hz,
        "disturbance": cfg.disturbance_enabled,
        "diverged": result.diverged, "end_reason": result.end_reason, "t_end_s": sim_time,
        "sim_time_s": sim_time, "wall_time_s": result.wall_time_s,
        "real_time_factor": sim_time / result.wall_time_s if result.wall_time_s > 0 else None,
        "saturation_counts": result.saturation_counts,
        "faults": result.fault_counts, "engine": result.engine,
        "fault_events": result.fault_events,
    })
    if result.x_estimate is not None:     # flown on the EKF's estimate: its errors
        m["state_source"] = "estimate"
        m.update(estimate_errors(result.t, result.x, result.x_estimate, cfg.metrics_from_s))
    if result.fault_events:
        m["fault_windows"] = fault_windows(result.fault_events, result.t,
                                           row_distances(result.x, result.ref, 0),
                                           cfg.metrics_from_s)
    return dict(sorted(m.items()))


def write_outputs(result: RunResult, out: Path, mode: str = "offline",
                  extra: dict | None = None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    metrics = run_metrics(result, mode)
    if extra:
        metrics.update(extra)
    # servo: the servos' positions, only for a run with servo dynamics (readers check for it);
    # an offline run's input flown and its sensors' samples (a graph run's are in its bag)
    extra_series = {} if result.servo is None else {"servo": result.servo}
    if result.u_flown is not None:
        extra_series.update(u_flown=result.u_flown, **sensor_columns(result))
    if result.x_estimate is not None:
        extra_series["x_estimate"] = result.x_estimate
    np.savez_compressed(out / "timeseries.npz", **extra_series, t=result.t, x=result.x,
                        u=result.u,
                        d_true=result.d_true, d_hat=result.d_hat, ref=result.ref,
                        ref_paper=result.ref_paper, virtual=result.virtual,
                        state_columns=np.array(STATE_COLUMNS), ref_columns=np.array(REF_COLUMNS),
                        input_columns=np.array(INPUT_NAMES),
                        virtual_columns=np.array(("r13_d", "r23_d", "p_d", "q_d")),
                        frame=np.array("NED world / FRD body (paper frames), SI units"))
    tmp = out / "metrics.json.tmp"
    tmp.write_text(json.dumps(metrics, indent=2) + "\n")
    tmp.replace(out / "metrics.json")  # never leave a half-written metrics.json
    return metrics
