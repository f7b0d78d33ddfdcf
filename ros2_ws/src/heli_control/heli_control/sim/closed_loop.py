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

from collections.abc import Callable
import time

import numpy as np

from heli_control.control.trajectories import ReferenceSample, Trajectory
from heli_control.sim.config import RunConfig
from heli_control.sim.run_result import SIGNALS, RunResult, end_condition, fault_counts
from heli_control.sim.state_estimate import OnboardEstimate
from heli_msgs_py.wire import frames
from heli_sim.physics.command_gate import CommandGate
from heli_sim.physics.fault_schedule import FaultTimeline
from heli_sim.physics.faults import FaultInjector
from heli_sim.physics.servos import ServoModel, servos_move_in


def simulate_python(cfg: RunConfig, trajectory: Trajectory | None = None,
                    progress: Callable[[float], None] | None = None,
                    paper_trajectory: Trajectory | None = None) -> RunResult:
    """The offline loop in Python (:func:`heli_control.sim.engines.simulate` with
    ``engine="python"``)."""
    parts = cfg.build()
    plant, observer, controller = parts.plant, parts.observer, parts.controller
    side = _PlantSide(cfg, plant)
    x_first = side.injector.measure(plant.x)
    # state_source estimate: the observer and the controller fly on the EKF's estimate
    onboard = OnboardEstimate(cfg, plant.x) if cfg.state_source == "estimate" else None
    x_meas0 = frames.state_through_wire(x_first) if cfg.wire_roundtrip else x_first
    # The corrected reference starts at the state as the trajectory node decodes it.
    traj = trajectory or cfg.trajectory(x_meas0)
    period_ns = cfg.control_period_ns
    n = cfg.sample_count
    wall0 = time.perf_counter()
    # The references at every stamp at once: row k of sample_array is traj.sample(t_k), what the
    # trajectory node publishes, to the last bit (tests/test_trajectories.py).
    stamps = cfg.sample_stamps_s()
    ref_rows = traj.sample_array(stamps)
    out = {k: [] for k in SIGNALS if k not in ("ref", "ref_paper")}     # those from ref_rows
    end_reason, diverged = "completed", False
    sat: dict[str, int] = {}
    every = max(1, int(round(1e9 / period_ns)))
    u_flown = np.zeros(4)     # what the rotor flew over the period before (trim before t = 0)
    for k in range(n):
        t = (k * period_ns) * 1e-9  # the sample's stamp, as the nodes read it
        side.begin(k)
        x = plant.x
        d_true = plant.disturbance(t, x)
        ref = ReferenceSample.from_array(t, ref_rows[k])
        x_out = x_first if k == 0 else side.injector.measure(x)
        if onboard is not None:
            x_out = onboard.at(k, x, u_flown, d_true, plant.params)
            out["x_estimate"].append(x_out)
        if cfg.wire_roundtrip:
            # What the nodes decode from Odometry and MultiDOFJointTrajectory
            # (ENU/FLU on the wire): same numbers, same round-off.
            x_meas = frames.state_through_wire(x_out)
            ref_in = ReferenceSample.from_array(t, frames.reference_through_wire(ref_rows[k]))
        else:
            x_meas, ref_in = x_out, ref
        d_hat = observer.update(x_meas) if observer is not None else np.zeros(6)
        u = controller.compute(x_meas, ref_in, d_hat)
        for name in controller.status.saturated:
            sat[name] = sat.get(name, 0) + 1
        out["t"].append(t)
        out["x"].append(x.copy())
        out["u"].append(u)
        out["d_true"].append(d_true)
        out["d_hat"].append(d_hat.copy())
        out["virtual"].append(np.concatenate([controller.status.r1d, controller.status.omega1d]))
        out["servo"].append(side.servos.positions)
        out["u_flown"].append(u_flown)
        ended = end_condition(cfg, t, x, ref, plant.disturbance)
        if ended is not None:
            end_reason, diverged = ended
            break
        if progress is not None and k % every == 0:
            progress(t)
        u_plant, _ = side.gate.admit(u)  # as the plant node: refused, the last valid one flies
        if observer is not None:        # the observer's model of the input: what the plant applies
            observer.set_command(u_plant)
        if k < n - 1:
            u_flown = side.fly(t, u_plant)
    arr = {k: np.asarray(v) for k, v in out.items()}
    count = len(arr["t"])
    arr["ref"] = ref_rows[:count]
    arr["ref_paper"] = (paper_trajectory or parts.paper_trajectory).sample_array(stamps[:count])
    wall = time.perf_counter() - wall0
    return RunResult(cfg, arr["t"], arr["x"], arr["u"], arr["d_true"], arr["d_hat"], arr["ref"],
                     arr["ref_paper"], arr["virtual"], end_reason, diverged, wall, sat,
                     **side.outcome(cfg, arr, count), u_flown=arr["u_flown"],
                     x_estimate=arr["x_estimate"] if onboard is not None else None)


class _PlantSide:
    """The plant node's part of a sample, as the offline loop flies it: the fault timeline's
    switches, the faults on the odometry and the command (heli_sim.physics.faults), the gate,
    the servos and the actuator limits, then the plant's step."""

    def __init__(self, cfg: RunConfig, plant) -> None:
        self.plant, self.plant_cfg, self.h = plant, cfg.plant_config(), cfg.control_period_s
        self.timeline = FaultTimeline(cfg.faults, cfg.control_period_ns)
        self.changes = {c.k: c.config for c in self.timeline.changes}
        self.injector = FaultInjector(self.timeline.initial, self.h, self.timeline.draws)
        self.gate = CommandGate(self.plant_cfg.actuator_limits)
        self.servos = ServoModel.of(self.plant_cfg, self.h, self.timeline.initial)

    def begin(self, k: int) -> None:
        """Sample k begins: the faults the timeline switches there, first."""
        if k in self.changes:
            faults = self.changes[k]
            self.injector.reconfigure(faults)
            self.plant_cfg.switch_faults(self.plant, faults)
            self.servos.switch_faults(self.plant_cfg, self.h, faults)

    def fly(self, t: float, u_plant: np.ndarray) -> np.ndarray:
        """The plant integrates the period after t with what the rotor gets for the command
        u_plant (through the faults, the servos and the limits); returns that input."""
        u_flown = self.gate.clamp(self.servos.step(self.injector.actuate(t, u_plant)))
        self.plant.step(u_flown, self.h)
        return u_flown

    def outcome(self, cfg: RunConfig, arr: dict, count: int) -> dict:
        """RunResult's fields of the plant's side: what the faults did, their events, the
        servos' positions (when they moved as servos)."""
        moved = servos_move_in(self.plant_cfg, self.timeline.configs)
        return {"fault_counts": fault_counts(cfg.faults, self.injector.counters,
                                             self.gate.clamped, self.gate.refused),
                "fault_events": [e.as_dict() for e in self.timeline.events_until(count - 1)],
                "servo": arr["servo"] if moved else None}
