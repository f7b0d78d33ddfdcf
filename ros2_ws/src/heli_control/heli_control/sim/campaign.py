"""Monte Carlo campaigns: many offline runs, vectorised or compiled, on all cores or on Dask.

``scripts/campaign.sh --runs N --controller dobc,bsmc --vary seed,wind,mass --out DIR``

Run i of the campaign is flown by every listed controller with the same
draw, so DOBC and BSMC are compared run by run. What ``--vary`` draws, from
``numpy.random.default_rng(campaign_seed)``:

* ``seed``: the disturbance seed (Δ of Section 5) is ``i`` (else 0 for all);
* ``wind``: the wind scale, uniform in [0.5, 2.0] (else 1);
* ``mass``: the plant's mass factor, uniform in [0.8, 1.2]
  (:meth:`HelicopterParams.with_mass_factor`; the controller keeps the nominal
  model, so this is model mismatch) (else 1).

Each chunk of runs (a worker's job) runs on one of two engines that compute the
same numbers (tests/test_batch.py, tests/test_compiled_loop.py): the vectorised
batch (:mod:`heli_control.sim.batch`, numpy across the runs) or the compiled loop
one run after another (:mod:`heli_control.sim.compiled_loop`). ``engine="auto"``
takes the batch from :data:`MIN_BATCH` runs per chunk, where it is the faster.

Outputs in DIR: ``results.csv`` (one row per run), ``summary.json``
(distribution figures per controller, throughput) and ``errors.png`` (position
RMS distributions, DOBC vs BSMC run by run, control total variation).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import ExitStack, contextmanager
import csv
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, Sequence

import numpy as np

from heli_control.sim.batch import simulate_batch
from heli_control.sim.config import CONTROLLERS, RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.run_files import run_metrics
from heli_msgs_py.params.param_file import ParameterError

VARY = ("seed", "wind", "mass")
WIND_RANGE = (0.5, 2.0)
MASS_RANGE = (0.8, 1.2)
COLUMNS = ("run", "controller", "seed", "wind_scale", "mass_factor", "end_reason", "diverged",
           "t_end_s", "rms_pos_error_m", "max_pos_error_m", "final_pos_error_m",
           "rms_pos_error_vs_paper_m", "rms_yaw_error_rad", "max_abs_roll_rad",
           "max_abs_pitch_rad", "tv_col", "tv_lon", "tv_lat", "tv_ped", "observer_rms_dV",
           "observer_rms_dOmega")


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


def _configs(base: RunConfig, controller: str, rows: list[dict]) -> list[RunConfig]:
    nominal = base.plant_params
    return [base.with_(controller=controller, seed=r["seed"], wind_scale=r["wind_scale"],
                       plant_params=nominal.with_mass_factor(r["mass_factor"]),
                       model_params=nominal)
            for r in rows]


#: From this many runs per chunk the vectorised batch beats the compiled loop run by run
#: (measured, one core, 5 s DOBC slalom at 1 kHz without the wire: batch 0.069 / 0.023 /
#: 0.013 s per run at N = 50 / 200 / 500, compiled 0.016 s per run); the results are the same.
MIN_BATCH = 400
ENGINES = ("auto", "batch", "compiled")


def _check_engine(engine: str) -> None:
    if engine not in ENGINES:
        raise ParameterError(f"--engine: unknown '{engine}' (choose from {', '.join(ENGINES)})")


def _outcomes(cfgs: list[RunConfig], engine: str = "auto"):
    if engine == "batch" or (engine == "auto" and len(cfgs) >= MIN_BATCH):
        for o in simulate_batch(cfgs, record=False):
            yield o.end_reason, o.diverged, o.t_end_s, o.metrics
        return
    for cfg in cfgs:
        res = simulate(cfg.with_(wire_roundtrip=False), engine="compiled")
        m = run_metrics(res)
        yield res.end_reason, res.diverged, float(res.t[-1]), m


def run_chunk(base: RunConfig, controller: str, rows: list[dict],
              engine: str = "auto") -> list[dict]:
    """One chunk: the table rows of ``rows`` flown by ``controller`` (a worker's job), on
    ``engine``."""
    _check_engine(engine)
    out = []
    for r, (end_reason, diverged, t_end, m) in zip(
            rows, _outcomes(_configs(base, controller, rows), engine)):
        tv, obs = m["control_total_variation"], m["observer_rms_error"] or {}
        out.append({**r, **{k: m[k] for k in COLUMNS if k in m}, "controller": controller,
                    "end_reason": end_reason, "diverged": diverged, "t_end_s": t_end,
                    **{f"tv_{c}": tv[c] for c in ("col", "lon", "lat", "ped")},
                    "observer_rms_dV": obs.get("dV"),
                    "observer_rms_dOmega": obs.get("dOmega")})
    return out


def _chunks(rows: list[dict], n: int) -> list[list[dict]]:
    size = max(1, math.ceil(len(rows) / n))
    return [rows[i:i + size] for i in range(0, len(rows), size)]


class _Bar:
    """tqdm progress bar over runs (stderr), or nothing."""

    def __init__(self, total: int, enabled: bool):
        self.bar = None
        if enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=total, unit="run", desc="campaign", file=sys.stderr,
                            smoothing=0.0)

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def write(self, line: str) -> None:
        """A line of news above the bar (stderr), shown whether or not the bar is."""
        if self.bar is not None:
            self.bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


#: ``scheduler`` value for a Dask LocalCluster of ``workers`` processes on this machine.
LOCAL_SCHEDULER = "local"
#: How long a campaign waits for the first worker of a Dask scheduler before it gives up (s).
WORKER_TIMEOUT_S = 60.0


class SchedulerError(RuntimeError):
    """A Dask scheduler that cannot run the campaign (unreachable, or no worker joined)."""


@contextmanager
def _dask_client(scheduler: str, workers: int, worker_timeout_s: float, say):
    """A connected Dask client with at least one worker, or SchedulerError.

    ``scheduler``: an address (``tcp://host:8786``) or :data:`LOCAL_SCHEDULER` (a LocalCluster of
    ``workers`` single-threaded processes, on 127.0.0.1, without dashboards)."""
    from dask.distributed import Client, LocalCluster
    with ExitStack() as stack:
        if scheduler == LOCAL_SCHEDULER:
            cluster = stack.enter_context(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, worker_dashboard_address=None))
            client = stack.enter_context(Client(cluster))
        else:
            try:
                client = stack.enter_context(Client(scheduler, timeout=worker_timeout_s))
            except (OSError, TimeoutError) as exc:
                raise SchedulerError(f"--scheduler {scheduler}: cannot connect within "
                                     f"{worker_timeout_s:g} s ({exc})") from None
        if not client.scheduler_info().get("workers"):
            say(f"waiting up to {worker_timeout_s:g} s for workers at {client.scheduler.address}")
            try:
                client.wait_for_workers(1, timeout=worker_timeout_s)
            except TimeoutError:
                raise SchedulerError(f"--scheduler {scheduler}: no worker joined "
                                     f"{client.scheduler.address} within {worker_timeout_s:g} s"
                                     f" (start one: dask worker {client.scheduler.address})"
                                     ) from None
        yield client


def run_campaign(runs: int, controllers: Sequence[str] = CONTROLLERS,
                 vary: Sequence[str] = VARY, duration_s: float = 25.0,
                 control_rate_hz: float = 1000.0, workers: int | None = None,
                 scheduler: str | None = None, out: str | Path | None = None,
                 campaign_seed: int = 0, chunks_per_worker: int = 2, progress: bool = True,
                 base: RunConfig | None = None, engine: str = "auto",
                 worker_timeout_s: float = WORKER_TIMEOUT_S) -> list[dict]:
    """Run the campaign and return the results table (one dict per run, keys :data:`COLUMNS`).

    ``workers``: processes on this machine (default: all cores); ``scheduler``: a Dask
    distributed scheduler address (``tcp://host:8786``) to run the chunks on instead, or
    ``"local"`` for a Dask LocalCluster of ``workers`` processes here; a scheduler without a
    worker after ``worker_timeout_s`` raises :class:`SchedulerError`. With ``out``, writes
    results.csv, summary.json and errors.png there. ``engine``: see the module docstring.
    """
    _check_engine(engine)
    for c in controllers:
        if c not in CONTROLLERS:
            raise ParameterError(f"--controller: unknown '{c}' "
                                 f"(choose from {', '.join(CONTROLLERS)})")
    base = base or RunConfig.from_files(duration_s=duration_s, control_rate_hz=control_rate_hz)
    rows = draws(runs, vary, campaign_seed)
    workers = workers or os.cpu_count() or 1
    jobs = [(c, ch) for c in controllers for ch in _chunks(rows, workers * chunks_per_worker)]
    bar = _Bar(runs * len(controllers), progress)
    wall0 = time.perf_counter()
    table: list[dict] = []
    try:
        if scheduler:
            from dask.distributed import as_completed as dask_completed
            with _dask_client(scheduler, workers, worker_timeout_s, bar.write) as client:
                futures = [client.submit(run_chunk, base, c, ch, engine, pure=False)
                           for c, ch in jobs]
                for fut in dask_completed(futures):
                    res = fut.result()
                    table += res
                    bar.update(len(res))
        elif workers == 1:
            for c, ch in jobs:
                res = run_chunk(base, c, ch, engine)
                table += res
                bar.update(len(res))
        else:
            with ProcessPoolExecutor(workers) as pool:
                futures = [pool.submit(run_chunk, base, c, ch, engine) for c, ch in jobs]
                for fut in as_completed(futures):
                    res = fut.result()
                    table += res
                    bar.update(len(res))
    finally:
        bar.close()
    wall = time.perf_counter() - wall0
    table.sort(key=lambda r: (controllers.index(r["controller"]), r["run"]))
    if out is not None:
        write_outputs(table, Path(out), {
            "runs": runs, "controllers": list(controllers), "vary": list(vary),
            "duration_s": base.duration_s, "control_rate_hz": base.control_rate_hz,
            "workers": workers, "scheduler": scheduler, "engine": engine,
            "wall_time_s": wall,
            "runs_per_s": len(table) / wall if wall > 0 else None})
    return table


def summary(table: list[dict]) -> dict[str, Any]:
    """Per controller: completed/diverged/infeasible counts and position-RMS percentiles."""
    out = {}
    for c in sorted({r["controller"] for r in table}):
        rows = [r for r in table if r["controller"] == c]
        rms = np.array([r["rms_pos_error_m"] for r in rows if r["rms_pos_error_m"] is not None],
                       dtype=float)
        out[c] = {"runs": len(rows),
                  "completed": sum(r["end_reason"] == "completed" for r in rows),
                  "diverged": sum(bool(r["diverged"]) for r in rows),
                  "infeasible": sum(r["end_reason"].startswith("infeasible") for r in rows),
                  "rms_pos_error_m": (
                      ({f"p{q}": float(np.percentile(rms, q)) for q in (5, 50, 95)}
                       | {"mean": float(rms.mean())}) if rms.size else None)}
    return out


def write_outputs(table: list[dict], out: Path, meta: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in table:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in COLUMNS})
    (out / "summary.json").write_text(
        json.dumps({**meta, "summary": summary(table)}, indent=1) + "\n")
    plot_summary(table, out / "errors.png")


def plot_summary(table: list[dict], path: Path) -> None:
    """Position RMS histograms per controller, DOBC vs BSMC run by run, and control total
    variation."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ctrls = sorted({r["controller"] for r in table})
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for c in ctrls:
        v = [r["rms_pos_error_m"] for r in table
             if r["controller"] == c and r["rms_pos_error_m"] is not None]
        axes[0].hist(v, bins=40, alpha=0.6, label=f"{c.upper()} (n={len(v)})")
    axes[0].set(xlabel="position RMS error (m), t >= 5 s", ylabel="runs",
                title="Error distributions")
    axes[0].legend()
    by = {c: {r["run"]: r for r in table if r["controller"] == c} for c in ctrls}
    if {"dobc", "bsmc"} <= set(ctrls):
        common = [i for i in by["dobc"]
                  if i in by["bsmc"] and by["dobc"][i]["rms_pos_error_m"] is not None
                  and by["bsmc"][i]["rms_pos_error_m"] is not None]
        d = [by["dobc"][i]["rms_pos_error_m"] for i in common]
        b = [by["bsmc"][i]["rms_pos_error_m"] for i in common]
        axes[1].scatter(b, d, s=6)
        hi = max(d + b) if common else 1.0
        axes[1].plot([0, hi], [0, hi], "k--", lw=0.8)
        axes[1].set(xlabel="BSMC position RMS (m)", ylabel="DOBC position RMS (m)",
                    title="DOBC vs BSMC, same draw")
    else:
        axes[1].set_axis_off()
    chans = ("col", "lon", "lat", "ped")
    for k, c in enumerate(ctrls):
        med = [np.nanmedian([r[f"tv_{ch}"] if r[f"tv_{ch}"] is not None else np.nan
                             for r in table if r["controller"] == c]) for ch in chans]
        axes[2].bar(np.arange(4) + 0.4 * k, med, width=0.4, label=c.upper())
    axes[2].set_xticks(np.arange(4) + 0.2, chans)
    axes[2].set(yscale="log", ylabel="median total variation (rad)",
                title="Control activity (chattering)")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
