"""Vectorised closed loop: N offline runs at once, numpy across the batch dimension.

Every equation is the core's own, called on columns of shape (N,) instead of
floats (:mod:`heli_sim.numerics.columns`): the plant (12)-(15) through
:func:`heli_sim.physics.model.derivative_columns` and
:func:`heli_sim.numerics.integrator.integrate_held`, the observer (31)-(32)
through :meth:`DisturbanceObserver.update_columns`, the
DOBC/BSMC step (40)-(89) through :meth:`BacksteppingController.compute_columns`.
The loop is :func:`heli_control.sim.engines.simulate`'s, in the same order.

Runs may differ by seed (Δ), uncertainty and wind scales and by the plant's
and model's Table 1 (mass studies); runs that differ otherwise (controller,
scenario, rate, gains, ...) are grouped and each group is run vectorised. The
reference is the same for a group, so it is sampled once per step.

Each run ends on its own, at the sample :func:`run_result.end_condition`
would end it (the reason text is that function's); finished runs stay in the
arrays, unrecorded.

The batch passes no signal through the ROS wire conversions: each run is
``simulate(cfg.with_(wire_roundtrip=False))``, and equals it to the last bit
(the test). The wire's round-off (~1e-16 per sample) is physically nothing,
but the super-twisting terms |e|^{1/2} amplify any such perturbation, so
series with and without it drift apart (by up to ~0.1 in some states over
25 s of seed 0); statistics over runs do not depend on it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
import math
import time

import numpy as np

from heli_control.control.backstepping import BacksteppingCoefficients
from heli_control.control.trajectories import ReferenceSample
from heli_control.sim.config import RunConfig
from heli_control.sim.metrics import CHANNELS
from heli_control.sim.run_result import RunResult, end_condition, python_loop_only
from heli_sim.numerics.columns import BATCH
from heli_sim.numerics.integrator import integrate_held
from heli_sim.physics.disturbance import uncertainty_product, wind
from heli_sim.physics.model import HelicopterParams, ModelCoefficients, derivative_columns
from heli_sim.physics.safety import MAX_ABS_COMMAND_RAD

#: RunConfig fields that may differ between the runs of one vectorised group.
PER_RUN_FIELDS = ("seed", "uncertainty_scale", "wind_scale", "plant_params", "model_params")


def group_key(cfg: RunConfig) -> str:
    """Runs with equal keys share everything but :data:`PER_RUN_FIELDS` and run in one batch."""
    return repr(replace(cfg, seed=0, uncertainty_scale=1.0, wind_scale=1.0,
                        plant_params=HelicopterParams(), model_params=None))


@dataclass
class BatchDisturbance:
    """d(t, x) = uncertainty_scale·Δ x + wind_scale·d_wind(t) of Section 5 for N runs (Δ per
    run)."""

    delta: np.ndarray              # (N, 6, 12)
    uncertainty_scale: np.ndarray  # (N,); 0 where the disturbance is off
    wind_scale: np.ndarray         # (N,)

    @classmethod
    def of(cls, cfgs: Sequence[RunConfig]) -> "BatchDisturbance":
        ds = [c.plant_config().disturbance() for c in cfgs]
        on = np.array([1.0 if d.enabled else 0.0 for d in ds])
        return cls(np.stack([d.delta for d in ds]),
                   on * np.array([d.uncertainty_scale for d in ds]),
                   on * np.array([d.wind_scale for d in ds]))

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """(6, N) for states x (12, N)."""
        # per run Δx, the same sums in the same order as a single run's
        dx = uncertainty_product(self.delta, x.T).T
        return self.uncertainty_scale * dx + self.wind_scale * wind(t)[:, None]


class StreamingMetrics:
    """The tracking/control/observer metrics of :func:`heli_control.sim.metrics.compute_metrics`,
    accumulated sample by sample for N runs (no time series kept); the test checks both agree."""

    def __init__(self, n: int, metrics_from_s: float, with_observer: bool):
        z = lambda: np.zeros(n)  # noqa: E731
        self.from_s, self.with_observer = metrics_from_s, with_observer
        self.count, self.sq_pos, self.sq_paper, self.sq_yaw = z(), z(), z(), z()
        self.max_pos, self.final_pos, self.max_roll, self.max_pitch = z(), z(), z(), z()
        self.sq_obs_v, self.sq_obs_w = z(), z()
        self.tv = np.zeros((4, n))
        self.max_u = np.zeros((4, n))
        self.u_last: np.ndarray | None = None

    def add(self, t: float, rec: np.ndarray, x, u, ref: np.ndarray, ref_paper: np.ndarray,
            d_true, d_hat) -> None:
        """One sample; ``rec`` (N,) bool: runs that record this sample."""
        pos_err = np.sqrt(sum((x[i] - ref[i]) ** 2 for i in range(3)))
        self.final_pos = np.where(rec, pos_err, self.final_pos)
        self.max_roll = np.where(rec, np.maximum(self.max_roll, np.abs(x[6])), self.max_roll)
        self.max_pitch = np.where(rec, np.maximum(self.max_pitch, np.abs(x[7])), self.max_pitch)
        u = np.asarray(u)
        if self.u_last is not None:
            self.tv += np.where(rec, np.abs(u - self.u_last), 0.0)
        self.u_last = u
        self.max_u = np.where(rec, np.maximum(self.max_u, np.abs(u)), self.max_u)
        if t < self.from_s:
            return
        # ended runs may hold NaN: never multiply
        add = lambda v: np.where(rec, v, 0.0)  # noqa: E731
        self.count += add(1.0)
        self.sq_pos += add(pos_err ** 2)
        self.max_pos = np.where(rec, np.maximum(self.max_pos, pos_err), self.max_pos)
        self.sq_paper += add(sum((x[i] - ref_paper[i]) ** 2 for i in range(3)))
        yaw_err = np.arctan2(np.sin(ref[9] - x[8]), np.cos(ref[9] - x[8]))
        self.sq_yaw += add(yaw_err ** 2)
        if self.with_observer:
            e = [a - b for a, b in zip(d_hat, d_true)]
            self.sq_obs_v += add(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
            self.sq_obs_w += add(e[3] ** 2 + e[4] ** 2 + e[5] ** 2)

    def result(self, i: int) -> dict:
        n = self.count[i]
        rms = (lambda s: _finite(math.sqrt(s[i] / n))) if n > 0 else (lambda s: None)
        return {
            "rms_pos_error_m": rms(self.sq_pos),
            "rms_pos_error_vs_paper_m": rms(self.sq_paper),
            "max_pos_error_m": _finite(self.max_pos[i]) if n > 0 else None,
            "final_pos_error_m": _finite(self.final_pos[i]),
            "rms_yaw_error_rad": rms(self.sq_yaw),
            "max_abs_roll_rad": _finite(self.max_roll[i]),
            "max_abs_pitch_rad": _finite(self.max_pitch[i]),
            "control_total_variation": {c: _finite(self.tv[k, i])
                                        for k, c in enumerate(CHANNELS)},
            "max_abs_control": {c: _finite(self.max_u[k, i]) for k, c in enumerate(CHANNELS)},
            "observer_rms_error": ({"dV": rms(self.sq_obs_v), "dOmega": rms(self.sq_obs_w)}
                                   if self.with_observer else None),
        }


def _finite(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass
class BatchOutcome:
    """How one run of a batch ended, with its streamed metrics (``record=False``)."""

    config: RunConfig
    end_reason: str
    diverged: bool
    t_end_s: float
    metrics: dict
    saturation_counts: dict


def simulate_batch(cfgs: Sequence[RunConfig], record: bool = True,
                   progress: Callable[[int], None] | None = None) -> list:
    """Run every configuration (without the wire round trip).

    Returns, in input order, a :class:`RunResult` per run (``record=True``, the time series as
    ``simulate`` gives them) or a :class:`BatchOutcome` (``record=False``: metrics only, memory
    independent of the duration). ``progress(k)`` is called with the number of runs just
    finished.
    """
    for c in cfgs:
        why = python_loop_only(c)
        if why is not None:
            raise ValueError("simulate_batch runs the fault-free plant without actuator limits; "
                             f"for {why} use engines.simulate")
    cfgs = [c.with_(wire_roundtrip=False) for c in cfgs]
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(cfgs):
        groups.setdefault(group_key(c), []).append(i)
    out: list = [None] * len(cfgs)
    for idx in groups.values():
        for i, r in zip(idx, _run_group([cfgs[i] for i in idx], record, progress)):
            out[i] = r
    return out


def _run_group(cfgs: list[RunConfig], record: bool, progress) -> list:
    cfg0 = cfgs[0]
    n_runs = len(cfgs)
    controller = cfg0.build_controller()
    observer = cfg0.build_observer()
    cc = BacksteppingCoefficients.stack([c.model_params or c.plant_params for c in cfgs])
    pc = ModelCoefficients.stack([c.plant_params for c in cfgs])
    dist = BatchDisturbance.of(cfgs)
    scalar_dist = [c.plant_config().disturbance() for c in cfgs]
    plant0 = cfg0.plant_config().build()
    x0 = plant0.x
    traj = cfg0.trajectory(x0)
    paper_traj = cfg0.paper_trajectory()
    period_ns, h = cfg0.control_period_ns, cfg0.control_period_s
    substeps = plant0.substeps_for(h)
    n = cfg0.sample_count

    zeros = np.zeros(n_runs)
    X = np.repeat(x0[:, None], n_runs, axis=1)
    t_plant = plant0.t
    u_prev = [zeros] * 4
    # what the plant applies: the last command that passed safety.command_problem
    u_valid = [zeros] * 4
    c_state = controller.initial_state(zeros)
    o_state = observer.initial_state() if observer is not None else None
    active = np.ones(n_runs, dtype=bool)
    end = [("completed", False)] * n_runs
    last_k = np.full(n_runs, n - 1)
    sat = [dict() for _ in range(n_runs)]
    g = np.array([c.plant_params.gravity_m_s2 for c in cfgs])
    feas = cfg0.feasibility_check and cfg0.disturbance_enabled
    series = {k: [] for k in ("x", "u", "d_true", "d_hat", "virtual")} if record else None
    shared = {"t": [], "ref": [], "ref_paper": []}
    stream = (None if record
              else StreamingMetrics(n_runs, cfg0.metrics_from_s, observer is not None))
    wall0 = time.perf_counter()
    with np.errstate(all="ignore"):   # runs that have ended keep being integrated, unrecorded
        for k in range(n):
            t = (k * period_ns) * 1e-9
            ref = traj.sample(t)
            ref_arr = ref.as_array()
            ref_in = ref_arr.tolist()
            ref_paper = paper_traj.sample(t).as_array()
            xs = list(X)
            d_true = dist(t, X)
            if observer is not None:
                d_hat, o_state = observer.update_columns(BATCH, cc.model, o_state, xs, u_valid)
            else:
                d_hat = [zeros] * 6
            u, c_state, flags, r1d, om1d = controller.compute_columns(
                BATCH, cc, c_state, xs, ref_in, d_hat, u_prev)
            # The controller's non-finite-input guard: hold the last command.
            bad_in = ~(np.isfinite(X).all(axis=0) & np.isfinite(np.array(d_hat)).all(axis=0))
            u = [np.where(bad_in, a, b) for a, b in zip(u_prev, u)]
            for name, f in ([("non_finite_input", bad_in)]
                            + [(nm, np.asarray(f) & ~bad_in) for nm, f in flags]):
                hit = np.flatnonzero(np.asarray(f) & active)
                for i in hit:
                    sat[i][name] = sat[i].get(name, 0) + 1
            shared["t"].append(t)
            if record:
                shared["ref"].append(ref_arr)
                shared["ref_paper"].append(ref_paper)
                series["x"].append(X.T.copy())
                series["u"].append(np.array(u).T)
                series["d_true"].append(d_true.T)
                series["d_hat"].append(np.array(d_hat).T)
                series["virtual"].append(np.array([*r1d, *om1d]).T)
            else:
                stream.add(t, active, X, u, ref_arr, ref_paper, d_true, d_hat)
            # End conditions, vectorised; the reason text is end_condition's for that run.
            ended = _maybe_ended(cfg0, X, ref, d_true, dist, t, g, feas) & active
            for i in np.flatnonzero(ended):
                why = end_condition(cfgs[i], t, X[:, i].copy(), ref, scalar_dist[i])
                if why is not None:
                    end[i], active[i], last_k[i] = why, False, k
                    if progress is not None:
                        progress(1)
            if not active.any():
                break
            # The plant refuses non-finite or out-of-range commands and keeps the last valid
            # one.
            U = np.array(u)
            refused = ~(np.isfinite(U).all(axis=0)
                        & (np.abs(U) <= MAX_ABS_COMMAND_RAD).all(axis=0))
            u_valid = [np.where(refused, a, b) for a, b in zip(u_valid, u)]
            if k < n - 1:
                u_held = u_valid

                def f(tt, xx, u_held=u_held):
                    return np.array(derivative_columns(BATCH, pc, list(xx), u_held, dist(tt, xx)))

                X, t_plant = integrate_held(f, t_plant, X, h, substeps)
                u_prev = u
    wall = time.perf_counter() - wall0
    if progress is not None and active.any():
        progress(int(active.sum()))
    results = []
    for i, cfg in enumerate(cfgs):
        reason, diverged = end[i]
        m = last_k[i] + 1
        if record:
            results.append(RunResult(
                cfg, np.asarray(shared["t"][:m]),
                np.array([a[i] for a in series["x"][:m]]),
                np.array([a[i] for a in series["u"][:m]]),
                np.array([a[i] for a in series["d_true"][:m]]),
                np.array([a[i] for a in series["d_hat"][:m]]),
                np.asarray(shared["ref"][:m]), np.asarray(shared["ref_paper"][:m]),
                np.array([a[i] for a in series["virtual"][:m]]),
                reason, diverged, wall / n_runs, sat[i], engine="batch"))
        else:
            results.append(BatchOutcome(cfg, reason, diverged, float(shared["t"][m - 1]),
                                        stream.result(i), sat[i]))
    return results


def _maybe_ended(cfg: RunConfig, X: np.ndarray, ref: ReferenceSample, d_true,
                 dist: BatchDisturbance, t: float, g: np.ndarray,
                 feasibility: bool) -> np.ndarray:
    """Runs for which :func:`run_result.end_condition` may fire at this sample (it decides)."""
    tilt = cfg.divergence_tilt_rad
    cand = ~np.isfinite(X).all(axis=0) | (np.abs(X[6]) > tilt) | (np.abs(X[7]) > tilt)
    err = np.sqrt(sum((X[i] - ref.pos[i]) ** 2 for i in range(3)))
    cand |= err > cfg.divergence_position_m
    cand |= np.sqrt(X[3] ** 2 + X[4] ** 2 + X[5] ** 2) > cfg.lost_speed_m_s
    cand |= np.sqrt(X[0] ** 2 + X[1] ** 2 + X[2] ** 2) > cfg.lost_distance_m
    if feasibility:
        x_path = np.zeros((12, 1))
        x_path[0:3, 0], x_path[3:6, 0], x_path[8, 0] = ref.pos, ref.vel, ref.yaw
        d_path = dist(t, np.repeat(x_path, X.shape[1], axis=1))
        a = [ref.acc[0] - d_path[0], ref.acc[1] - d_path[1], ref.acc[2] - g - d_path[2]]
        n = np.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
        # tilt > limit  <=>  -a_z/|a| < cos(limit); margin so that round-off never hides a case
        cand |= (n == 0.0) | (-a[2] / np.where(n > 0, n, 1.0)
                              < math.cos(cfg.feasibility_max_tilt_rad) + 1e-9)
    return cand
