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
same numbers (tests/test_batch.py, tests/test_compiled_loop.py): the compiled loop
one run after another (:mod:`heli_control.sim.compiled_loop`, the default and the
faster) or the vectorised batch (:mod:`heli_control.sim.batch`, numpy across the runs).

With ``--fault NAME`` (repeatable, the catalogue's names, heli_control/sim/fault_catalogue.py)
every draw is also flown with each fault, and the rows say which (column ``fault``; ``none``
for the fault-free runs, which ``--fault none`` keeps among them). Faults fly on the compiled
loop.

Outputs in DIR: ``results.csv`` (one row per run, written as the chunks finish, in
run order), ``summary.json`` (distribution figures per controller, throughput,
peak memory) and ``errors.png`` (position RMS distributions, DOBC vs BSMC run by
run, control total variation). With DIR the rows are not held in memory: the
summary and the figure keep eight values per run.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import ExitStack, contextmanager
import csv
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
from resource import RUSAGE_SELF, getrusage
import sys
import time
from typing import Any, Sequence

import numpy as np

from heli_control.control.trajectories import MAX_ORDER, Trajectory
from heli_control.sim.batch import simulate_batch
from heli_control.sim.config import CONTROLLERS, RunConfig
from heli_control.sim.fault_catalogue import FAULTS, fault_config
from heli_control.sim.process_memory import retain_freed_memory
from heli_msgs_py.params.param_file import ParameterError

VARY = ("seed", "wind", "mass")
WIND_RANGE = (0.5, 2.0)
MASS_RANGE = (0.8, 1.2)
COLUMNS = ("run", "controller", "fault", "seed", "wind_scale", "mass_factor", "end_reason",
           "diverged", "t_end_s", "rms_pos_error_m", "max_pos_error_m", "final_pos_error_m",
           "rms_pos_error_vs_paper_m", "rms_yaw_error_rad", "max_abs_roll_rad",
           "max_abs_pitch_rad", "tv_col", "tv_lon", "tv_lat", "tv_ped", "observer_rms_dV",
           "observer_rms_dOmega")
TV_COLUMNS = ("tv_col", "tv_lon", "tv_lat", "tv_ped")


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


def _check_engine(engine: str) -> None:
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
    # same reference and is compared with the same raw one, each sampled once.
    reference = _SampledOnce(cfgs[0].trajectory()) if cfgs else None
    paper = _SampledOnce(cfgs[0].paper_trajectory()) if cfgs else None
    for cfg in cfgs:
        # reduced to its metrics as it flies: no time series kept (compiled_loop)
        o = fly_for_metrics(cfg.with_(wire_roundtrip=False), reference, paper)
        yield o.end_reason, o.diverged, o.t_end_s, o.metrics


def run_chunk(base: RunConfig, controller: str, rows: list[dict],
              engine: str = "compiled", fault: str = "none") -> list[dict]:
    """One chunk: the table rows of ``rows`` flown by ``controller`` with the catalogue's
    ``fault`` (a worker's job), on ``engine``."""
    _check_engine(engine)
    out = []
    for r, (end_reason, diverged, t_end, m) in zip(
            rows, _outcomes(_configs(base, controller, rows, fault), engine)):
        tv, obs = m["control_total_variation"], m["observer_rms_error"] or {}
        out.append({**r, **{k: m[k] for k in COLUMNS if k in m}, "controller": controller,
                    "fault": fault,
                    "end_reason": end_reason, "diverged": diverged, "t_end_s": t_end,
                    **{col: tv[col[3:]] for col in TV_COLUMNS},
                    "observer_rms_dV": obs.get("dV"),
                    "observer_rms_dOmega": obs.get("dOmega")})
    return out


def _job(base: RunConfig, controller: str, fault: str, rows: list[dict],
         engine: str) -> tuple[list[dict], float]:
    """A worker's job: :func:`run_chunk`'s rows, and the worker process's peak resident memory
    so far (MiB). The process keeps freed memory for its next runs (process_memory)."""
    retain_freed_memory()
    return run_chunk(base, controller, rows, engine, fault), _peak_rss_mib(RUSAGE_SELF)


def _chunks(rows: list[dict], n: int, max_size: int | None = None) -> list[list[dict]]:
    """``rows`` in order, in about ``n`` chunks of at most ``max_size`` rows."""
    size = max(1, math.ceil(len(rows) / n))
    if max_size is not None:
        size = min(size, max_size)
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


@dataclass
class CampaignResult:
    """What a campaign gives back: per-controller summary, throughput, peak memory, and the
    rows (only when they were not streamed to an output directory)."""

    summary: dict[str, Any]
    runs: int                   # table rows: draws x controllers x faults
    wall_time_s: float
    #: peak resident set size, MiB: "main" (this process, over its whole life), "worker" (the
    #: largest any worker process reached, as the workers report it with their rows)
    peak_rss_mib: dict[str, float]
    rows: list[dict] | None

    @property
    def runs_per_s(self) -> float:
        return self.runs / self.wall_time_s if self.wall_time_s > 0 else math.inf


class _Tally:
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


class _InOrder:
    """Rows of finished jobs passed on in job order: a job that finishes before an earlier one
    waits here (so results.csv is in run order whatever the completion order)."""

    def __init__(self, sink):
        self.sink, self.next, self.waiting = sink, 0, {}

    def put(self, job: int, rows: list[dict]) -> None:
        self.waiting[job] = rows
        while self.next in self.waiting:
            for r in self.waiting.pop(self.next):
                self.sink(r)
            self.next += 1


def _csv_value(v) -> Any:
    return "" if v is None else v


def _peak_rss_mib(who: int) -> float:
    return getrusage(who).ru_maxrss / 1024.0     # Linux: KiB


def run_campaign(runs: int, controllers: Sequence[str] = CONTROLLERS,
                 vary: Sequence[str] = VARY, duration_s: float = 25.0,
                 control_rate_hz: float = 1000.0, workers: int | None = None,
                 scheduler: str | None = None, out: str | Path | None = None,
                 campaign_seed: int = 0, chunks_per_worker: int = 2, progress: bool = True,
                 base: RunConfig | None = None, engine: str = "compiled",
                 worker_timeout_s: float = WORKER_TIMEOUT_S,
                 faults: Sequence[str] = ("none",)) -> CampaignResult:
    """Run the campaign; its rows (one dict per run, keys :data:`COLUMNS`) in run order.

    ``workers``: processes on this machine (default: all cores); ``scheduler``: a Dask
    distributed scheduler address (``tcp://host:8786``) to run the chunks on instead, or
    ``"local"`` for a Dask LocalCluster of ``workers`` processes here; a scheduler without a
    worker after ``worker_timeout_s`` raises :class:`SchedulerError`. With ``out``, the rows go
    to results.csv there as they come (not kept: ``rows`` is None), then summary.json and
    errors.png; without it they are returned. ``engine``: see the module docstring.
    ``faults``: the catalogue's faults every draw is flown with (``none``: fault-free).
    """
    _check_engine(engine)
    for c in controllers:
        if c not in CONTROLLERS:
            raise ParameterError(f"--controller: unknown '{c}' "
                                 f"(choose from {', '.join(CONTROLLERS)})")
    for f in faults:
        if f not in FAULTS:
            raise ParameterError(f"--fault: unknown '{f}' (choose from {', '.join(FAULTS)})")
    base = base or RunConfig.from_files(duration_s=duration_s, control_rate_hz=control_rate_hz)
    draws_ = draws(runs, vary, campaign_seed)
    workers = workers or os.cpu_count() or 1
    max_size = COMPILED_CHUNK_RUNS if engine == "compiled" else None
    jobs = [(c, f, ch) for c in controllers for f in faults
            for ch in _chunks(draws_, workers * chunks_per_worker, max_size)]
    flown = runs * len(controllers) * len(faults)
    bar = _Bar(flown, progress)
    wall0 = time.perf_counter()
    with ExitStack() as stack:
        rows_out = _RowSink(out, stack)
        ordered = _InOrder(rows_out.take)
        worker_rss = 0.0

        def done(job: int, result: tuple[list[dict], float]) -> None:
            nonlocal worker_rss
            rows, rss = result
            worker_rss = max(worker_rss, rss)
            ordered.put(job, rows)
            bar.update(len(rows))

        stack.callback(bar.close)
        _execute(jobs, base, engine, scheduler, workers, worker_timeout_s, done, stack, bar)
    wall = time.perf_counter() - wall0
    tally = rows_out.tally
    result = CampaignResult(tally.summary(), flown, wall,
                            {"main": _peak_rss_mib(RUSAGE_SELF), "worker": worker_rss},
                            rows_out.kept)
    if out is not None:
        out = Path(out)
        (out / "summary.json").write_text(json.dumps({
            "runs": runs, "controllers": list(controllers), "faults": list(faults),
            "vary": list(vary),
            "duration_s": base.duration_s, "control_rate_hz": base.control_rate_hz,
            "workers": workers, "scheduler": scheduler, "engine": engine,
            "wall_time_s": wall, "runs_per_s": result.runs_per_s,
            "peak_rss_mib": result.peak_rss_mib, "summary": result.summary}, indent=1) + "\n")
        plot_summary(tally, out / "errors.png")
    return result


class _RowSink:
    """Where a campaign's rows go, in run order: tallied, then kept (no ``out``) or written to
    results.csv in ``out``, the file opened with the first row (a campaign that never ran
    writes none)."""

    def __init__(self, out: str | Path | None, stack: ExitStack) -> None:
        self.out, self.stack = out, stack
        self.tally = _Tally()
        self.kept: list[dict] | None = [] if out is None else None
        self.writer: csv.DictWriter | None = None

    def take(self, row: dict) -> None:
        self.tally.add(row)
        if self.kept is not None:
            self.kept.append(row)
            return
        if self.writer is None:
            out_dir = Path(self.out)
            out_dir.mkdir(parents=True, exist_ok=True)
            fh = self.stack.enter_context(open(out_dir / "results.csv", "w", newline=""))
            self.writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            self.writer.writeheader()
        self.writer.writerow({k: _csv_value(row.get(k)) for k in COLUMNS})


def _execute(jobs, base: RunConfig, engine: str, scheduler: str | None, workers: int,
             worker_timeout_s: float, done, stack: ExitStack, bar) -> None:
    """Run every job (controller, chunk of draws), on Dask, in this process or on a pool of
    ``workers`` processes; ``done(job index, result)`` as each finishes."""
    if scheduler:
        from dask.distributed import as_completed as dask_completed
        client = stack.enter_context(
            _dask_client(scheduler, workers, worker_timeout_s, bar.write))
        futures = {client.submit(_job, base, c, f, ch, engine, pure=False): i
                   for i, (c, f, ch) in enumerate(jobs)}
        for fut in dask_completed(futures):
            done(futures[fut], fut.result())
            fut.release()
    elif workers == 1:
        for i, (c, f, ch) in enumerate(jobs):
            done(i, _job(base, c, f, ch, engine))
    else:
        with ProcessPoolExecutor(workers) as pool:
            futures = {pool.submit(_job, base, c, f, ch, engine): i
                       for i, (c, f, ch) in enumerate(jobs)}
            for fut in as_completed(futures):
                done(futures.pop(fut), fut.result())


def plot_summary(tally: _Tally, path: Path) -> None:
    """Position RMS histograms per controller (and fault), DOBC vs BSMC (or each fault against
    none) run by run, and control total variation."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = tally.by
    ctrls = sorted(by)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for c in ctrls:
        v = [r for r in by[c]["rms"] if r is not None]
        axes[0].hist(v, bins=40, alpha=0.6, label=f"{c.upper()} (n={len(v)})")
    axes[0].set(xlabel="position RMS error (m), t >= 5 s", ylabel="runs",
                title="Error distributions")
    axes[0].legend()
    # run by run, the same draw: DOBC against BSMC, or else each fault against no fault
    pairs = ([("bsmc", "dobc")] if {"dobc", "bsmc"} <= set(ctrls)
             else [(c.split("+")[0], c) for c in ctrls if "+" in c and c.split("+")[0] in by])
    hi = 0.0
    for x_group, y_group in pairs:
        rms = {c: dict(zip(by[c]["run"], by[c]["rms"])) for c in (x_group, y_group)}
        common = [i for i, v in rms[y_group].items()
                  if v is not None and rms[x_group].get(i) is not None]
        xs, ys = [rms[x_group][i] for i in common], [rms[y_group][i] for i in common]
        axes[1].scatter(xs, ys, s=6, label=y_group.upper())
        hi = max([hi, *xs, *ys])
    if pairs:
        axes[1].plot([0, hi or 1.0], [0, hi or 1.0], "k--", lw=0.8)
        faults = pairs[0] != ("bsmc", "dobc")
        axes[1].set(xlabel=f"{'without the fault' if faults else 'BSMC'}: position RMS (m)",
                    ylabel=f"{'with the fault' if faults else 'DOBC'}: position RMS (m)",
                    title="Same draw: " + ("with and without each fault" if faults
                                           else "DOBC vs BSMC"))
        if faults:
            axes[1].legend()
    else:
        axes[1].set_axis_off()
    width = 0.8 / max(len(ctrls), 1)
    for k, c in enumerate(ctrls):
        med = [np.nanmedian([np.nan if v is None else v for v in by[c][col]])
               for col in TV_COLUMNS]
        axes[2].bar(np.arange(4) + width * k, med, width=width, label=c.upper())
    axes[2].set_xticks(np.arange(4) + 0.4 - width / 2, [col[3:] for col in TV_COLUMNS])
    axes[2].set(yscale="log", ylabel="median total variation (rad)",
                title="Control activity (chattering)")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
