"""The offline closed loop: plant, observer, trajectory and controller in one process.

It calls the same objects in the same order as one lockstep step of the node
graph (plant → odometry → observer and trajectory → controller → plant):

    x_k  = plant state at t_k
    ref_k = trajectory.sample(t_k)
    d̂_k  = observer.update(x_k)               (DOBC only; BSMC uses d̂ = 0)
    u_k  = controller.compute(x_k, ref_k, d̂_k)
    observer.set_command(u_k)
    plant integrates [t_k, t_k+1] with u_k held (RK4 substeps)

A run ends when the duration is reached, when the vehicle is lost (attitude
beyond the divergence limit, non-finite state), or when the manoeuvre becomes
infeasible: the thrust vector the reference demands, a = P̈_d - g e3 - d_V,
must point upward (body z down means T < 0) within the tilt limit, and no
controller that vectors thrust can follow the path once it does not.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from heli_control.config import RunConfig
from heli_control.disturbance_observer import DisturbanceObserver
from heli_control.trajectories import ReferenceSample, Trajectory
from heli_msgs_py import frames
from heli_sim.faults import FaultInjector, clamp_to_limits
from heli_sim.integrator import HelicopterPlant
from heli_sim.model import POS, VEL
from heli_sim.safety import command_problem, vehicle_lost

SIGNALS = ("t", "x", "u", "d_true", "d_hat", "ref", "ref_paper", "virtual")


@dataclass
class RunResult:
    """Time series (one row per control sample) and how the run ended."""

    config: RunConfig
    t: np.ndarray
    x: np.ndarray          # (n, 12) state at t_k
    u: np.ndarray          # (n, 4) command answering x_k
    d_true: np.ndarray     # (n, 6) d(t_k, x_k)
    d_hat: np.ndarray      # (n, 6) observer estimate (zeros for BSMC)
    ref: np.ndarray        # (n, 12) reference given to the controller (ReferenceSample.as_array)
    ref_paper: np.ndarray  # (n, 12) raw eq. (95) reference at t_k
    virtual: np.ndarray    # (n, 4) virtual controls [R_1d (68), Ω_1d (73)] (diagnostics)
    end_reason: str
    diverged: bool
    wall_time_s: float
    saturation_counts: dict[str, int] = field(default_factory=dict)
    fault_counts: dict[str, object] = field(default_factory=dict)   # plant: dropped, clamped (see heli_sim.faults)
    engine: str = "python"   # what ran the loop: python, compiled (heli_control.compiled_loop), batch, graph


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


def end_condition(cfg: RunConfig, t: float, x: np.ndarray, ref, disturbance) -> tuple[str, bool] | None:
    """(end_reason, diverged) if the run must end at sample (t, x), else None.

    Used by the offline loop and by the run monitor of the node graph, so both
    end a run at the same sample for the same reason.
    """
    lost = vehicle_lost(x, cfg.divergence_tilt_rad, cfg.lost_speed_m_s, cfg.lost_distance_m)
    if lost:
        return f"diverged: {lost} at t={t:.3f} s", True
    err = float(np.linalg.norm(x[POS] - ref.pos))
    if err > cfg.divergence_position_m:
        return f"diverged: position error {err:.1f} m > {cfg.divergence_position_m:.0f} m at t={t:.3f} s", True
    if cfg.feasibility_check and cfg.disturbance_enabled:
        # Disturbance along the path: d at the reference position, velocity
        # and heading, level and not rotating, so the verdict is a property
        # of the seed and the path, the same for every controller.
        x_path = np.zeros(12)
        x_path[POS], x_path[VEL], x_path[8] = ref.pos, ref.vel, ref.yaw
        d_path = disturbance(t, x_path)
        g = cfg.plant_params.gravity_m_s2
        tilt, mag = required_thrust_tilt(ref.acc, d_path[:3], g)
        if tilt > cfg.feasibility_max_tilt_rad:
            return (f"infeasible: the path needs thrust tilted {math.degrees(tilt):.0f} deg "
                    f"(> {math.degrees(cfg.feasibility_max_tilt_rad):.0f} deg) with |a| = {mag:.2f} m/s^2 "
                    f"at t={t:.3f} s (vertical disturbance d_w = {d_path[2]:.2f} m/s^2 against g = {g:.2f})"), False
    return None


ENGINES = ("auto", "compiled", "python")


def python_loop_only(cfg: RunConfig) -> str | None:
    """What of ``cfg`` only the Python loop models (faults, the plant's actuator limits), or None.

    The compiled loop and the batch engine run the fault-free plant without limits.
    """
    if cfg.faults.active():
        return f"faults ({', '.join(cfg.faults.active())})"
    if cfg.plant_actuator_limits_enabled:
        return "plant.actuator_limits_enabled"
    return None


def simulate(cfg: RunConfig, trajectory: Trajectory | None = None,
             progress: Callable[[float], None] | None = None, engine: str = "auto") -> RunResult:
    """Run ``cfg`` and return the time series; ``progress(t)`` is called once per simulated second.

    ``engine``: "python" runs the loop below; "compiled" runs the same loop and
    equations compiled (:mod:`heli_control.compiled_loop`: the same RunResult to
    the last bit, ~40x faster at 1 kHz; the first run on a machine compiles it,
    ~15 s); "auto" (default) takes the compiled one unless the run has faults
    or plant actuator limits, which only the Python loop models.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine != "python":
        from heli_control import compiled_loop    # numba is imported only for this
        why = python_loop_only(cfg)
        if why is None or engine == "compiled":
            return compiled_loop.simulate_compiled(cfg, trajectory, progress)
    return simulate_python(cfg, trajectory, progress)


def simulate_python(cfg: RunConfig, trajectory: Trajectory | None = None,
                    progress: Callable[[float], None] | None = None) -> RunResult:
    """The offline loop in Python (:func:`simulate` with ``engine="python"``)."""
    parts = cfg.build()
    plant: HelicopterPlant = parts.plant
    observer: DisturbanceObserver | None = parts.observer
    controller = parts.controller
    # Faults act where the plant node applies them: on the odometry it
    # publishes and on the command it integrates (heli_sim.faults).
    pcfg = cfg.plant_config()
    injector = FaultInjector(cfg.faults, cfg.control_period_s)
    limits = pcfg.actuator_limits
    clamped: dict[str, int] = {}
    u_valid, rejected = np.zeros(4), 0
    x_first = injector.measure(plant.x)
    x_meas0 = frames.state_through_wire(x_first) if cfg.wire_roundtrip else x_first
    # The corrected reference starts at the state as the trajectory node decodes it.
    traj = trajectory or cfg.trajectory(x_meas0)
    paper_traj = parts.paper_trajectory
    period_ns = cfg.control_period_ns
    h = cfg.control_period_s
    n = int(round(cfg.duration_s * 1e9 / period_ns)) + 1
    out = {k: [] for k in SIGNALS}
    end_reason, diverged = "completed", False
    sat: dict[str, int] = {}
    every = max(1, int(round(1e9 / period_ns)))
    wall0 = time.perf_counter()
    for k in range(n):
        t = (k * period_ns) * 1e-9  # the sample's stamp, as the nodes read it
        x = plant.x
        d_true = plant.disturbance(t, x)
        ref = traj.sample(t)
        x_out = x_first if k == 0 else injector.measure(x)
        if cfg.wire_roundtrip:
            # What the nodes decode from Odometry and MultiDOFJointTrajectory
            # (ENU/FLU on the wire): same numbers, same round-off.
            x_meas = frames.state_through_wire(x_out)
            ref_in = ReferenceSample.from_array(t, frames.reference_through_wire(ref.as_array()))
        else:
            x_meas, ref_in = x_out, ref
        if observer is not None:
            d_hat = observer.update(x_meas)
        else:
            d_hat = np.zeros(6)
        u = controller.compute(x_meas, ref_in, d_hat)
        for name in controller.status.saturated:
            sat[name] = sat.get(name, 0) + 1
        out["t"].append(t)
        out["x"].append(x.copy())
        out["u"].append(u)
        out["d_true"].append(d_true)
        out["d_hat"].append(d_hat.copy())
        out["ref"].append(ref.as_array())
        out["ref_paper"].append(paper_traj.sample(t).as_array())
        out["virtual"].append(np.concatenate([controller.status.r1d, controller.status.omega1d]))
        ended = end_condition(cfg, t, x, ref, plant.disturbance)
        if ended is not None:
            end_reason, diverged = ended
            break
        if progress is not None and k % every == 0:
            progress(t)
        if command_problem(u):          # as the plant node: refused, the last valid command kept
            rejected += 1
            u_plant = u_valid
        else:
            u_plant = u_valid = u
        if observer is not None:        # the observer's model of the input: what the plant applies
            observer.set_command(u_plant)
        if k < n - 1:
            plant.step(clamp_to_limits(injector.actuate(t, u_plant), limits, clamped), h)
    wall = time.perf_counter() - wall0
    arr = {k: np.asarray(v) for k, v in out.items()}
    return RunResult(cfg, arr["t"], arr["x"], arr["u"], arr["d_true"], arr["d_hat"], arr["ref"],
                     arr["ref_paper"], arr["virtual"], end_reason, diverged, wall, sat,
                     fault_counts(injector, clamped, rejected))


def fault_counts(injector: FaultInjector, clamped: dict[str, int], rejected: int) -> dict[str, object]:
    """What the faults and the plant's limits did in a run (the plant node reports the same)."""
    c = injector.counters
    return {"active": injector.cfg.active(), "odometry_dropped": c.odometry_dropped,
            "commands_dropped": c.commands_dropped, "commands_clamped": dict(clamped),
            "rejected_commands": rejected}
