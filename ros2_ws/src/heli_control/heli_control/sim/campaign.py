"""A Monte Carlo campaign's computation: the draws, a chunk of them flown, the rows, the summary.

Run i of the campaign is flown by every listed controller with the same
draw, so DOBC and BSMC are compared run by run. What ``--vary`` draws, from
``numpy.random.default_rng(campaign_seed)``:

* ``seed``: the disturbance seed (Δ of Section 5) is ``i`` (else 0 for all);
* ``wind``: the wind scale, uniform in [0.5, 2.0] (else 1);
* ``mass``: the plant's mass factor, uniform in [0.8, 1.2]
  (:meth:`HelicopterParams.with_mass_factor`; the controller keeps the nominal
  model, so this is model mismatch) (else 1).

Each chunk of runs (a worker's job) runs on one of two engines that compute the
same numbers (tests/test_batch.py, tests/test_compiled_loop.py): the compiled loop
one run after another (:mod:`heli_control.sim.compiled_loop`, the default and the
faster) or the vectorised batch (:mod:`heli_control.sim.batch`, numpy across the runs).

With ``--fault NAME`` (repeatable, the catalogue's names, heli_sim/physics/fault_catalogue.py;
``NAME@START[-END]`` for a window of time, several entries separated by commas) every draw is
also flown with each fault, and the rows say which (column ``fault``; ``none`` for the
fault-free runs, which ``--fault none`` keeps among them). Faults fly on the compiled loop.

A row is one run's table line (keys :data:`COLUMNS`); :class:`Tally` keeps the eight values
per row that the summary and the figure need. The chunks are run on worker processes, and the
rows written, by :mod:`heli_control.campaigns.runner`.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from heli_control.control.trajectories import MAX_ORDER, Trajectory
from heli_control.sim.batch import simulate_batch
from heli_control.sim.config import CONTROLLERS, RunConfig
from heli_control.sim.fault_catalogue import fault_config
from heli_msgs_py.params.param_file import ParameterError
from heli_sim.physics.fault_schedule import measurement_faulted

VARY = ("seed", "wind", "mass")
WIND_RANGE = (0.5, 2.0)
MASS_RANGE = (0.8, 1.2)
COLUMNS = ("run", "controller", "fault", "seed", "wind_scale", "mass_factor", "end_reason",
           "diverged", "t_end_s", "rms_pos_error_m", "max_pos_error_m", "final_pos_error_m",
           "rms_pos_error_vs_paper_m", "rms_yaw_error_rad", "max_abs_roll_rad",
           "max_abs_pitch_rad", "tv_col", "tv_lon", "tv_lat", "tv_ped",
           "hf_share_col", "hf_share_lon", "hf_share_lat", "hf_share_ped",
           "std_about_mean_col", "std_about_mean_lon", "std_about_mean_lat", "std_about_mean_ped",
           "observer_rms_dV", "observer_rms_dOmega")
TV_COLUMNS = ("tv_col", "tv_lon", "tv_lat", "tv_ped")
#: The chattering measures of each input (metrics.chattering_metrics): column prefix -> key.
CHATTER_COLUMNS = {"hf_share_": "control_hf_power_share",
                   "std_about_mean_": "control_std_about_moving_mean_rad"}


def draws(runs: int, vary: Sequence[str], campaign_seed: int = 0) -> list[dict]:
    """The per-run variations (the same for every controller)."""
    bad = set(vary) - set(VARY)
    if bad:
        raise ParameterError(f"--vary: unknown {', '.join(sorted(bad))} "
                             f"(choose from {', '.join(VARY)})")
    if runs < 1:
        raise ParameterError(f"--runs must be >= 1, got {runs}")
    rng = np.random.default_rng(campaign_seed)
    wind = rng.uniform(*WIND_RANGE, size=runs)
    mass = rng.uniform(*MASS_RANGE, size=runs)
    return [{"run": i, "seed": i if "seed" in vary else 0,
             "wind_scale": float(wind[i]) if "wind" in vary else 1.0,
             "mass_factor": float(mass[i]) if "mass" in vary else 1.0} for i in range(runs)]


def _configs(base: RunConfig, controller: str, rows: list[dict],
             fault: str = "none") -> list[RunConfig]:
    nominal = base.plant_params
    # "none": the base's own faults (faults.yaml's, none by default)
    faults = base.faults if fault == "none" else fault_config(fault)
    return [base.with_(controller=controller, seed=r["seed"], wind_scale=r["wind_scale"],
                       plant_params=nominal.with_mass_factor(r["mass_factor"]),
                       model_params=nominal, faults=faults)
            for r in rows]


#: ``compiled`` (default): the compiled loop run by run; ``batch``: numpy across a chunk's runs
#: (the same results; the compiled loop is the quicker, docs/performance.md gives both).
ENGINES = ("compiled", "batch")
#: Runs per chunk of the compiled engine: small, so that rows reach results.csv (and the progress
#: bar) steadily and few finished chunks wait for an earlier one; large enough that a chunk's
#: fixed cost (sampling the two references) stays small against its runs.
COMPILED_CHUNK_RUNS = 20


def check_engine(engine: str) -> None:
    """ParameterError unless ``engine`` is one of :data:`ENGINES`."""
    if engine not in ENGINES:
        raise ParameterError(f"--engine: unknown '{engine}' (choose from {', '.join(ENGINES)})")


class _SampledOnce(Trajectory):
    """``trajectory`` whose table of samples is computed once per array of times, and shared:
    the runs of a chunk only read it, and their results are reduced to a row at once."""

    vectorised = True

    def __init__(self, trajectory: Trajectory):
        self.trajectory = trajectory
        self._times: np.ndarray | None = None
        self._rows: np.ndarray | None = None

    def derivatives(self, t, orders: int = MAX_ORDER + 1):
        return self.trajectory.derivatives(t, orders)

    def sample_array(self, ts: np.ndarray) -> np.ndarray:
        ts = np.asarray(ts, dtype=float)
        if self._times is None or not np.array_equal(ts, self._times):
            self._times, self._rows = ts.copy(), self.trajectory.sample_array(ts)
        return self._rows


def _outcomes(cfgs: list[RunConfig], engine: str = "compiled"):
    if engine == "batch":
        for o in simulate_batch(cfgs, record=False):
            yield o.end_reason, o.diverged, o.t_end_s, o.metrics
        return
    from heli_control.sim.compiled_loop import fly_for_metrics  # numba: only for this engine
    # The draws change neither the start nor the scenario: every run of the chunk flies the
    # same reference and is compared with the same raw one, each sampled once; unless a fault
    # changes what is measured, and so where the corrected reference starts (each run's own).
    shared = cfgs and not measurement_faulted(cfgs[0].faults)
    reference = _SampledOnce(cfgs[0].trajectory()) if shared else None
    paper = _SampledOnce(cfgs[0].paper_trajectory()) if cfgs else None
    for cfg in cfgs:
        # reduced to its metrics as it flies: no time series kept (compiled_loop)
        o = fly_for_metrics(cfg.with_(wire_roundtrip=False), reference, paper)
        yield o.end_reason, o.diverged, o.t_end_s, o.metrics


def run_chunk(base: RunConfig, controller: str, rows: list[dict],
              engine: str = "compiled", fault: str = "none") -> list[dict]:
    """One chunk: the table rows of ``rows`` flown by ``controller`` with the catalogue's
    ``fault`` (a worker's job), on ``engine``."""
    check_engine(engine)
    out = []
    for r, (end_reason, diverged, t_end, m) in zip(
            rows, _outcomes(_configs(base, controller, rows, fault), engine)):
        tv, obs = m["control_total_variation"], m["observer_rms_error"] or {}
        out.append({**r, **{k: m[k] for k in COLUMNS if k in m}, "controller": controller,
                    "fault": fault,
                    "end_reason": end_reason, "diverged": diverged, "t_end_s": t_end,
                    **{col: tv[col[3:]] for col in TV_COLUMNS},
                    **{prefix + c: v for prefix, key in CHATTER_COLUMNS.items()
                       for c, v in m[key].items()},
                    "observer_rms_dV": obs.get("dV"),
                    "observer_rms_dOmega": obs.get("dOmega")})
    return out


def _chunks(rows: list[dict], n: int, max_size: int | None = None) -> list[list[dict]]:
    """``rows`` in order, in about ``n`` chunks of at most ``max_size`` rows."""
    size = max(1, math.ceil(len(rows) / n))
    if max_size is not None:
        size = min(size, max_size)
    return [rows[i:i + size] for i in range(0, len(rows), size)]


def check_campaign(controllers: Sequence[str], faults: Sequence[str], engine: str) -> None:
    """ParameterError for a controller, a fault or an engine a campaign cannot fly."""
    check_engine(engine)
    for c in controllers:
        if c not in CONTROLLERS:
            raise ParameterError(f"--controller: unknown '{c}' "
                                 f"(choose from {', '.join(CONTROLLERS)})")
    for f in faults:
        try:
            fault_config(f)
        except ValueError as exc:
            raise ParameterError(f"--fault: {exc}") from None


def plan_jobs(draws_: list[dict], controllers: Sequence[str], faults: Sequence[str],
              engine: str, chunks: int) -> list[tuple[str, str, list[dict]]]:
    """The campaign's jobs (controller, fault, chunk of draws), in run order: for each
    controller and fault, the draws in about ``chunks`` chunks (at most
    :data:`COMPILED_CHUNK_RUNS` runs each on the compiled engine)."""
    max_size = COMPILED_CHUNK_RUNS if engine == "compiled" else None
    return [(c, f, ch) for c in controllers for f in faults
            for ch in _chunks(draws_, chunks, max_size)]


class Tally:
    """What the summary and the figure need of each row (eight values), row by row."""

    def __init__(self):
        self.by: dict[str, dict[str, list]] = {}

    @staticmethod
    def group(row: dict) -> str:
        """A row's group in the summary: its controller, with its fault if it has one."""
        fault = row.get("fault", "none")
        return row["controller"] if fault == "none" else f"{row['controller']}+{fault}"

    def add(self, row: dict) -> None:
        t = self.by.setdefault(self.group(row), {k: [] for k in (
            "run", "rms", "end_reason", "diverged", *TV_COLUMNS)})
        t["run"].append(row["run"])
        t["rms"].append(row["rms_pos_error_m"])
        t["end_reason"].append(row["end_reason"])
        t["diverged"].append(bool(row["diverged"]))
        for k in TV_COLUMNS:
            t[k].append(row[k])

    def summary(self) -> dict[str, Any]:
        """Per controller (and fault): completed/diverged/infeasible counts and position-RMS
        percentiles."""
        out = {}
        for c in sorted(self.by):
            t = self.by[c]
            rms = np.array([v for v in t["rms"] if v is not None], dtype=float)
            out[c] = {"runs": len(t["run"]),
                      "completed": sum(e == "completed" for e in t["end_reason"]),
                      "diverged": sum(t["diverged"]),
                      "infeasible": sum(e.startswith("infeasible") for e in t["end_reason"]),
                      "rms_pos_error_m": (
                          ({f"p{q}": float(np.percentile(rms, q)) for q in (5, 50, 95)}
                           | {"mean": float(rms.mean())}) if rms.size else None)}
        return out
