"""A closed-loop run's result and when a run ends: shared by every engine and the run
monitor."""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from heli_control.sim.config import RunConfig
from heli_sim.physics.faults import FaultConfig, FaultCounters
from heli_sim.physics.model import POS, VEL
from heli_sim.physics.safety import vehicle_lost

#: RunResult's time series; ``servo`` is None when the run has no servo dynamics.
SIGNALS = ("t", "x", "u", "d_true", "d_hat", "ref", "ref_paper", "virtual", "servo", "u_flown",
           "x_estimate")


@dataclass
class RunResult:
    """Time series (one row per control sample) and how the run ended."""

    config: RunConfig
    t: np.ndarray
    x: np.ndarray          # (n, 12) state at t_k
    u: np.ndarray          # (n, 4) command answering x_k
    d_true: np.ndarray     # (n, 6) d(t_k, x_k)
    d_hat: np.ndarray      # (n, 6) observer estimate (zeros for BSMC)
    ref: np.ndarray        # (n, 12) reference the controller gets (ReferenceSample.as_array)
    ref_paper: np.ndarray  # (n, 12) raw eq. (95) reference at t_k
    virtual: np.ndarray    # (n, 4) virtual controls [R_1d (68), Ω_1d (73)] (diagnostics)
    end_reason: str
    diverged: bool
    wall_time_s: float
    saturation_counts: dict[str, int] = field(default_factory=dict)
    # what the plant dropped and clamped (see heli_sim.physics.faults)
    fault_counts: dict[str, object] = field(default_factory=dict)
    # what ran the loop: python, compiled (heli_control.sim.compiled_loop), batch, graph
    engine: str = "python"
    # the faults switched during the run (heli_sim.physics.fault_schedule.FaultEvent.as_dict)
    fault_events: list[dict] = field(default_factory=list)
    # (n, 4) the servos' positions at t_k (heli_sim.physics.servos), or None without servo
    # dynamics
    servo: np.ndarray | None = None
    # (n, 4) the input the rotor flew over the period that ends at t_k, after the faults, the
    # servos and the limits (zeros at k = 0): what the sensors read (heli_sim.physics.sensors)
    u_flown: np.ndarray | None = None
    # (n, 12) the state estimate the observer and the controller flew on (state_source
    # estimate, heli_control.sim.state_estimate), or None when they flew on the odometry
    x_estimate: np.ndarray | None = None


def required_thrust_tilt(ref_acc: np.ndarray, d_v: np.ndarray, g: float) -> tuple[float, float]:
    """Tilt (rad) and magnitude (m/s²) of the specific thrust the path needs.

    From (13): P̈ = g e3 + R e3 T + d_V, so R e3 T = P̈_d - g e3 - d_V =: a. With
    T < 0 the body z axis is -a/‖a‖; its angle to the vertical is the tilt.
    """
    a = ref_acc - np.array([0.0, 0.0, g]) - d_v
    n = float(np.linalg.norm(a))
    if n == 0.0:
        return math.pi / 2, 0.0
    return math.acos(max(-1.0, min(1.0, -a[2] / n))), n


def end_condition(cfg: RunConfig, t: float, x: np.ndarray, ref,
                  disturbance) -> tuple[str, bool] | None:
    """(end_reason, diverged) if the run must end at sample (t, x), else None.

    Used by the offline loop and by the run monitor of the node graph, so both
    end a run at the same sample for the same reason.
    """
    lost = vehicle_lost(x, cfg.divergence_tilt_rad, cfg.lost_speed_m_s, cfg.lost_distance_m)
    if lost:
        return f"diverged: {lost} at t={t:.3f} s", True
    err = float(np.linalg.norm(x[POS] - ref.pos))
    if err > cfg.divergence_position_m:
        return (f"diverged: position error {err:.1f} m > {cfg.divergence_position_m:.0f} m "
                f"at t={t:.3f} s"), True
    if cfg.feasibility_check and cfg.disturbance_enabled:
        # Disturbance along the path: d at the reference position, velocity
        # and heading, level and not rotating, so the verdict is a property
        # of the seed and the path, the same for every controller.
        d_path = disturbance(t, path_state(ref))
        g = cfg.plant_params.gravity_m_s2
        tilt, mag = required_thrust_tilt(ref.acc, d_path[:3], g)
        if tilt > cfg.feasibility_max_tilt_rad:
            return (f"infeasible: the path needs thrust tilted {math.degrees(tilt):.0f} deg "
                    f"(> {math.degrees(cfg.feasibility_max_tilt_rad):.0f} deg) "
                    f"with |a| = {mag:.2f} m/s^2 at t={t:.3f} s "
                    f"(vertical disturbance d_w = {d_path[2]:.2f} m/s^2 against g = {g:.2f})"
                    ), False
    return None


def end_limits(cfg: RunConfig) -> list[float]:
    """The thresholds of :func:`end_candidates_columns` for ``cfg``: [tilt (rad), position
    error (m), speed (m/s), distance (m), g (m/s²), cos of the feasibility tilt, feasibility
    on (1 or 0)]."""
    return [cfg.divergence_tilt_rad, cfg.divergence_position_m, cfg.lost_speed_m_s,
            cfg.lost_distance_m, cfg.plant_params.gravity_m_s2,
            math.cos(cfg.feasibility_max_tilt_rad),
            1.0 if cfg.feasibility_check and cfg.disturbance_enabled else 0.0]


def end_candidates_columns(xp, x, ref, d_path, limits):
    """True where :func:`end_condition` may fire at this sample, on columns (the batch's runs,
    the compiled loop's traced program), which then decides and words the reason: the same
    thresholds (``limits``, :func:`end_limits`), the feasibility test with a margin so that
    round-off never hides a case. ``ref``: the reference row (ReferenceSample.as_array);
    ``d_path``: the disturbance along the path (end_condition's), zeros when feasibility is
    off."""
    tilt, pos_limit, speed_limit, distance_limit, g, feas_cos, feas_on = limits
    may = xp.nonfinite(x[0])
    for v in x[1:]:
        may = may | xp.nonfinite(v)
    may = may | (xp.abs(x[6]) > tilt) | (xp.abs(x[7]) > tilt)
    ex, ey, ez = x[0] - ref[0], x[1] - ref[1], x[2] - ref[2]
    may = may | (xp.sqrt(ex * ex + ey * ey + ez * ez) > pos_limit)
    may = may | (xp.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5]) > speed_limit)
    may = may | (xp.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) > distance_limit)
    # the thrust the path needs tilted beyond the limit: -a_z/|a| < cos(limit), a of
    # required_thrust_tilt
    ax, ay, az = ref[6] - d_path[0], ref[7] - d_path[1], ref[8] - g - d_path[2]
    na = xp.sqrt(ax * ax + ay * ay + az * az)
    infeasible = (na == 0.0) | (-az / xp.where(na > 0.0, na, 1.0) < feas_cos + 1e-9)
    return may | ((feas_on != 0.0) & infeasible)


def path_state(ref) -> np.ndarray:
    """The state end_condition evaluates the disturbance at along the path: the reference's
    position, velocity and heading, level and not rotating."""
    x_path = np.zeros(12)
    x_path[POS], x_path[VEL], x_path[8] = ref.pos, ref.vel, ref.yaw
    return x_path


def fault_counts(faults: FaultConfig, c: FaultCounters, clamped: dict[str, int],
                 rejected: int) -> dict[str, object]:
    """What the faults ``faults`` (counted in ``c``) and the plant's limits did in a run (the
    plant node reports the same). ``active``: the faults on for the whole run, and the
    schedule's windows."""
    active = faults.active()
    if faults.schedule:
        active["schedule"] = faults.schedule
    return {"active": active, "odometry_dropped": c.odometry_dropped,
            "commands_dropped": c.commands_dropped, "commands_clamped": dict(clamped),
            "rejected_commands": rejected}
