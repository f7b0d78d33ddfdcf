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
scenario, rate, gains, faults, ...) are grouped and each group is run vectorised. The
reference is the same for a group, so it is sampled once per step. The faults are the
Python loop's: one FaultConfig per group, so one set of seeded draws, the first sample
measured by its FaultInjector, the rest by faults.measure_into, actuate_into and gust_add
on its arrays with the runs as columns (FaultArrays.for_runs); then the servos
(heli_sim.physics.servos.servo_columns, positions per run).

Each run ends on its own, at the sample :func:`run_result.end_condition`
would end it (the candidates from :func:`run_result.end_candidates_columns`, the
reason text from end_condition); finished runs stay in the arrays, unrecorded.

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
import time

import numpy as np

from heli_control.control.backstepping import BacksteppingCoefficients
from heli_control.control.step_guard import guarded_step_columns
from heli_control.control.trajectories import ReferenceSample
from heli_control.sim.config import RunConfig
from heli_control.sim.metrics import initial_sums, metrics_of_sums, metrics_step_columns
from heli_control.sim.run_result import (
    RunResult,
    end_candidates_columns,
    end_condition,
    end_limits,
    fault_counts,
    path_state,
)
from heli_msgs_py.wire.frames import INPUT_NAMES
from heli_sim.numerics.columns import BATCH
from heli_sim.numerics.integrator import integrate_held
from heli_sim.physics import faults
from heli_sim.physics.command_gate import clamp_columns, gate_columns
from heli_sim.physics.disturbance import uncertainty_product, wind
from heli_sim.physics.fault_schedule import FaultTimeline, initial_faults
from heli_sim.physics.model import HelicopterParams, ModelCoefficients, derivative_columns
from heli_sim.physics.servos import ServoModel, servo_columns, servos_move_in

_SATURATED = np.frompyfunc(faults.saturated, 2, 1)    # faults.saturated over a column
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
    gust: tuple                    # the group's gust (faults.Gust.as_arrays)

    @classmethod
    def of(cls, cfgs: Sequence[RunConfig]) -> "BatchDisturbance":
        ds = [getattr(d, "base", d) for d in (c.plant_config().disturbance() for c in cfgs)]
        on = np.array([1.0 if d.enabled else 0.0 for d in ds])
        return cls(np.stack([d.delta for d in ds]),
                   on * np.array([d.uncertainty_scale for d in ds]),
                   on * np.array([d.wind_scale for d in ds]),
                   faults.Gust(initial_faults(cfgs[0].faults)).as_arrays())

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """(6, N) for states x (12, N), the gust added as faults.DisturbanceWithGust adds it."""
        # per run Δx, the same sums in the same order as a single run's
        dx = uncertainty_product(self.delta, x.T).T
        d = self.uncertainty_scale * dx + self.wind_scale * wind(t)[:, None]
        if self.gust[0][0] != 0.0:
            faults.gust_add(t, *self.gust, d)
        return d


@dataclass
class BatchOutcome:
    """How one run of a batch ended, with its streamed metrics (``record=False``)."""

    config: RunConfig
    end_reason: str
    diverged: bool
    t_end_s: float
    metrics: dict
    saturation_counts: dict
    fault_counts: dict


def simulate_batch(cfgs: Sequence[RunConfig], record: bool = True,
                   progress: Callable[[int], None] | None = None) -> list:
    """Run every configuration (without the wire round trip).

    Returns, in input order, a :class:`RunResult` per run (``record=True``, the time series as
    ``simulate`` gives them) or a :class:`BatchOutcome` (``record=False``: metrics only, memory
    independent of the duration). ``progress(k)`` is called with the number of runs just
    finished.
    """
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
    """The runs of one group, vectorised, in engines.simulate's order of a step."""
    group = _Group(cfgs, record)
    n = group.n
    wall0 = time.perf_counter()
    with np.errstate(all="ignore"):   # runs that have ended keep being integrated, unrecorded
        for k in range(n):
            t = (k * group.period_ns) * 1e-9
            if k in group.changes:
                group.switch_faults(group.changes[k])
            ref = group.traj.sample(t)
            u, d_true, d_hat = group.control(k, t, ref)
            group.keep_sample(k, t, ref, u, d_true, d_hat)
            for _ in range(group.end_runs(k, t, ref)):
                if progress is not None:
                    progress(1)
            if not group.active.any():
                break
            group.fly(k, t, u, last=k == n - 1)
    wall = time.perf_counter() - wall0
    if progress is not None and group.active.any():
        progress(int(group.active.sum()))
    return group.results(wall)


class _Group:
    """The state of one group of runs between samples, and the parts of a step."""

    def __init__(self, cfgs: list[RunConfig], record: bool) -> None:
        self.cfgs, self.record = cfgs, record
        cfg0 = cfgs[0]
        self.cfg0, n_runs = cfg0, len(cfgs)
        self.controller, self.observer = cfg0.build_controller(), cfg0.build_observer()
        self.cc = BacksteppingCoefficients.stack([c.model_params or c.plant_params for c in cfgs])
        self.pc = ModelCoefficients.stack([c.plant_config().true_params for c in cfgs])
        self.dist = BatchDisturbance.of(cfgs)
        self.scalar_dist = [c.plant_config().disturbance() for c in cfgs]
        plant0 = cfg0.plant_config().build()
        # The group's faults (one FaultConfig, so one set of draws): the first sample measured
        # by its FaultInjector, then faults.measure_into and actuate_into on its arrays per run,
        # switched at the samples of its timeline
        timeline = FaultTimeline(cfg0.faults, cfg0.control_period_ns)
        self.changes = {c.k: c.config for c in timeline.changes}
        self.events = timeline.events_until
        self.injector = injector = faults.FaultInjector(timeline.initial, cfg0.control_period_s,
                                                        timeline.draws)
        x_first = injector.measure(plant0.x)
        self.fa = injector.as_arrays(cfg0.sample_count).for_runs(n_runs)
        self.act_params = self.fa.params.copy()     # the saturation after actuate_into
        self.act_params[faults.P_SATURATED] = -1.0
        self.x_first, self.drops = np.repeat(x_first[:, None], n_runs, axis=1), [None] * n_runs
        self.traj, self.paper_traj = cfg0.trajectory(x_first), cfg0.paper_trajectory()
        self.period_ns, self.h = cfg0.control_period_ns, cfg0.control_period_s
        self.substeps, self.n = plant0.substeps_for(self.h), cfg0.sample_count
        self.zeros = zeros = np.zeros(n_runs)
        self.X, self.t_plant = np.repeat(plant0.x[:, None], n_runs, axis=1), plant0.t
        self.u_prev = [zeros] * 4
        # what the plant applies: the last command its gate accepted (trim before the first)
        self.u_valid = [zeros] * 4
        self.act_limits = cfg0.plant_config().actuator_limits
        # the servos after the faults (their positions as columns), before the limits
        servos = ServoModel.of(cfg0.plant_config(), self.h, timeline.initial)
        self.servo_p = servos.params.tolist() if servos.active else None
        self.servo_s = [zeros] * 4
        self.servo_dynamic = servos_move_in(cfg0.plant_config(), timeline.configs)
        self.refused, self.clamped = np.zeros(n_runs, dtype=int), np.zeros((4, n_runs), dtype=int)
        self.c_state = self.controller.initial_state(zeros)
        self.o_state = self.observer.initial_state() if self.observer is not None else None
        self.active = np.ones(n_runs, dtype=bool)
        self.end = [("completed", False)] * n_runs
        self.last_k = np.full(n_runs, self.n - 1)
        self.sat: list[dict[str, int]] = [dict() for _ in range(n_runs)]
        # end_condition's thresholds, g per run (the plants' Table 1 may differ)
        self.ends = end_limits(cfg0)
        self.ends[4] = np.array([c.plant_params.gravity_m_s2 for c in cfgs])
        self.u_flown = [zeros] * 4    # what the rotor flew over the period before
        self.series = ({k: [] for k in ("x", "u", "d_true", "d_hat", "virtual", "servo",
                                        "u_flown")}
                       if record else None)
        self.shared: dict[str, list] = {"t": [], "ref": [], "ref_paper": []}
        # record=False: each run's metrics as it flies (metrics.metrics_step_columns)
        self.sums = initial_sums(zeros, cfgs[0])

    def switch_faults(self, config: faults.FaultConfig) -> None:
        """From this sample on, the faults ``config`` (a timeline's change), with the group's
        draws: the injector goes on from the runs' fault state; the plants from their Table 1
        and gust under ``config``."""
        old = self.fa
        self.injector.take_state(old)
        self.injector.reconfigure(config)
        self.fa = replace(self.injector.as_arrays(0), noise=old.noise,
                          odometry_drops=old.odometry_drops, command_drops=old.command_drops)
        self.act_params = self.fa.params.copy()
        self.act_params[faults.P_SATURATED] = -1.0
        plants = [replace(c.plant_config(), faults=config) for c in self.cfgs]
        self.pc = ModelCoefficients.stack([p.true_params for p in plants])
        self.scalar_dist = [p.disturbance() for p in plants]
        self.dist.gust = faults.Gust(config).as_arrays()
        servos = ServoModel.of(self.cfg0.plant_config(), self.h, config)
        self.servo_p = servos.params.tolist() if servos.active else None

    def control(self, k: int, t: float, ref: ReferenceSample):
        """The odometry through the faults, the observer (31)-(32) and the controller at sample
        k: (u, d(t, x), d̂) columns."""
        a, x_meas, i = self.fa, self.x_first if k == 0 else self.X, k - 1
        # with sample k's draws; a group whose faults change keeps the last delivered always
        if k > 0 and (a.params[faults.P_MEASURED] != 0.0 or self.changes):
            x_meas = np.empty_like(self.X)
            faults.measure_into(self.X, a.params, a.noise_model, a.noise[min(i, len(a.noise) - 1)],
                                a.odometry_drops[min(i, len(a.odometry_drops) - 1)],
                                a.odometry_line, a.state, a.last_delivered, x_meas)
        xs, zeros = list(x_meas), self.zeros
        d_true = self.dist(t, self.X)
        if self.observer is not None:
            d_hat, self.o_state = self.observer.update_columns(BATCH, self.cc.model, self.o_state,
                                                               xs, self.u_valid)
        else:
            d_hat = [zeros] * 6
        u, self.c_state, flags, r1d, om1d = guarded_step_columns(
            BATCH, self.controller, self.cc, self.c_state, xs, ref.as_array().tolist(), d_hat,
            self.u_prev)
        self.virtual = [*r1d, *om1d]
        for name, f in flags:
            for i in np.flatnonzero(np.asarray(f) & self.active):
                self.sat[i][name] = self.sat[i].get(name, 0) + 1
        return u, d_true, d_hat

    def keep_sample(self, k: int, t: float, ref: ReferenceSample, u, d_true, d_hat) -> None:
        """Sample k recorded, or added to each run's metrics."""
        ref_arr = ref.as_array()
        ref_paper = self.paper_traj.sample(t).as_array()
        self.shared["t"].append(t)
        if self.record:
            series = self.series
            self.shared["ref"].append(ref_arr)
            self.shared["ref_paper"].append(ref_paper)
            series["x"].append(self.X.T.copy())
            series["u"].append(np.array(u).T)
            series["d_true"].append(d_true.T)
            series["d_hat"].append(np.array(d_hat).T)
            series["virtual"].append(np.array(self.virtual).T)
            series["servo"].append(np.array(self.servo_s).T)
            series["u_flown"].append(np.array(self.u_flown).T)
        else:
            self.sums = metrics_step_columns(
                BATCH, self.sums, list(self.X), ref_arr.tolist(), ref_paper.tolist(), u,
                self.u_prev, list(d_true), d_hat,
                (self.active, k > 0, t >= self.cfg0.metrics_from_s), self.observer is not None)

    def end_runs(self, k: int, t: float, ref: ReferenceSample) -> int:
        """End the runs end_condition ends at sample k (candidates from
        end_candidates_columns; the reason is end_condition's); how many ended."""
        n_runs = len(self.cfgs)
        d_path = (self.dist(t, np.repeat(path_state(ref)[:, None], n_runs, axis=1))
                  if self.ends[6] != 0.0 else np.zeros((6, n_runs)))
        may = end_candidates_columns(BATCH, list(self.X), ref.as_array().tolist(), list(d_path),
                                     self.ends) & self.active
        ended = 0
        for i in np.flatnonzero(may):
            why = end_condition(self.cfgs[i], t, self.X[:, i].copy(), ref, self.scalar_dist[i])
            if why is not None:
                self.end[i], self.active[i], self.last_k[i] = why, False, k
                self.drops[i] = self._drops()
                ended += 1
        return ended

    def _drops(self) -> faults.FaultCounters:
        s = self.fa.state
        return faults.FaultCounters(int(s[faults.S_ODOM_DROPPED]), int(s[faults.S_CMD_DROPPED]))

    def fly(self, k: int, t: float, u, last: bool) -> None:
        """The plant's gate on the commands u, then (but after the last sample) the plant
        integrated over the period with what it flies: through the link and actuator faults,
        held to the actuator limits."""
        self.u_valid, accepted = gate_columns(BATCH, u, self.u_valid)
        self.refused += self.active & ~accepted
        if last:
            return
        u_held, a, j = self.u_valid, self.fa, int(self.fa.params[faults.P_SATURATED])
        if a.params[faults.P_ACTUATED] != 0.0:
            # a new array each sample, never written after: a stuck channel's value is its row
            u_act = np.empty((4, len(self.cfgs)))
            faults.actuate_into(t, self.u_valid, self.act_params,
                                a.command_drops[min(k, len(a.command_drops) - 1)],
                                a.command_line, a.state, a.last_applied, u_act)
            u_held = list(u_act)
            if j >= 0:
                u_held[j] = _SATURATED(u_held[j], a.params[faults.P_SATURATION]).astype(float)
        elif self.changes:    # applied as it is: the last one applied, for a change to come
            a.last_applied[:] = np.array(self.u_valid)
        if self.servo_p is not None:
            self.servo_s, u_held = servo_columns(BATCH, self.servo_p, self.servo_s, u_held)
        else:     # the positions follow the command (a fault timeline may switch servos on)
            self.servo_s = list(u_held)
        if self.act_limits is not None:
            u_held, hits = clamp_columns(BATCH, u_held, self.act_limits.tolist())
            self.clamped += np.array(hits) & self.active
        pc, dist = self.pc, self.dist
        self.u_flown = [np.broadcast_to(np.asarray(c, dtype=float), self.zeros.shape)
                        for c in u_held]

        def f(tt, xx):
            return np.array(derivative_columns(BATCH, pc, list(xx), u_held, dist(tt, xx)))

        self.X, self.t_plant = integrate_held(f, self.t_plant, self.X, self.h, self.substeps)
        self.u_prev = u

    def results(self, wall: float) -> list:
        """Each run's RunResult (record) or BatchOutcome, in the group's order."""
        out, n_runs = [], len(self.cfgs)
        shared, series = self.shared, self.series
        for i, cfg in enumerate(self.cfgs):
            reason, diverged = self.end[i]
            m = self.last_k[i] + 1
            counts = fault_counts(
                cfg.faults, self.drops[i] or self._drops(),
                {c: int(v) for c, v in zip(INPUT_NAMES, self.clamped[:, i]) if v},
                int(self.refused[i]))
            if self.record:
                def run(name, i=i, m=m):
                    return np.array([a[i] for a in series[name][:m]])
                out.append(RunResult(
                    cfg, np.asarray(shared["t"][:m]), run("x"), run("u"), run("d_true"),
                    run("d_hat"), np.asarray(shared["ref"][:m]),
                    np.asarray(shared["ref_paper"][:m]), run("virtual"), reason, diverged,
                    wall / n_runs, self.sat[i], counts, engine="batch",
                    fault_events=[e.as_dict() for e in self.events(int(self.last_k[i]))],
                    servo=run("servo") if self.servo_dynamic else None,
                    u_flown=run("u_flown")))
            else:
                out.append(BatchOutcome(
                    cfg, reason, diverged, float(shared["t"][m - 1]),
                    metrics_of_sums([a[i] for a in self.sums], self.observer is not None),
                    self.sat[i], counts))
        return out
