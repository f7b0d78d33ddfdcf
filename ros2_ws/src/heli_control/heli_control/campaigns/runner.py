"""A Monte Carlo campaign run: its jobs on worker processes, the rows in run order, the outputs.

``scripts/campaign.sh --runs N --controller dobc,bsmc --vary seed,wind,mass --out DIR``

What a campaign draws and flies, and its rows, are :mod:`heli_control.sim.campaign`'s; here the
chunks of draws run in this process, on all cores or on Dask
(:mod:`heli_control.campaigns.executors`), each worker reporting its peak memory with its rows.

Outputs in DIR: ``results.csv`` (one row per run, written as the chunks finish, in
run order), ``summary.json`` (distribution figures per controller, throughput,
peak memory) and ``errors.png`` (position RMS distributions, DOBC vs BSMC run by
run, control total variation). With DIR the rows are not held in memory: the
summary and the figure keep eight values per run.
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass
import math
import os
from pathlib import Path
from resource import RUSAGE_SELF, getrusage
import time
from typing import Any, Sequence

from heli_control.campaigns.executors import WORKER_TIMEOUT_S, InJobOrder, execute
from heli_control.campaigns.progress import ProgressBar
from heli_control.recording.campaign_figure import plot_summary
from heli_control.recording.campaign_files import ResultsCsv, write_summary
from heli_control.sim.campaign import (
    VARY,
    Tally,
    check_campaign,
    draws,
    plan_jobs,
    run_chunk,
)
from heli_control.sim.config import CONTROLLERS, RunConfig
from heli_control.sim.process_memory import retain_freed_memory


def peak_rss_mib(who: int = RUSAGE_SELF) -> float:
    """The peak resident set size of ``who`` (a ``resource.RUSAGE_*``), MiB."""
    return getrusage(who).ru_maxrss / 1024.0     # Linux: KiB


def campaign_job(base: RunConfig, controller: str, fault: str, rows: list[dict],
                 engine: str) -> tuple[list[dict], float]:
    """A worker's job: :func:`~heli_control.sim.campaign.run_chunk`'s rows, and the worker
    process's peak resident memory so far (MiB). The process keeps freed memory for its next
    runs (process_memory)."""
    retain_freed_memory()
    return run_chunk(base, controller, rows, engine, fault), peak_rss_mib(RUSAGE_SELF)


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


class _RowSink:
    """Where a campaign's rows go, in run order: tallied, then kept (no ``out``) or written to
    results.csv in ``out``."""

    def __init__(self, out: str | Path | None, stack: ExitStack) -> None:
        self.tally = Tally()
        self.kept: list[dict] | None = [] if out is None else None
        self.csv = None if out is None else ResultsCsv(out, stack)

    def take(self, row: dict) -> None:
        self.tally.add(row)
        if self.kept is not None:
            self.kept.append(row)
            return
        self.csv.write(row)


class _Collector:
    """A finished job's result taken in: its rows passed on in job order to ``sink`` and
    counted on the bar, the largest worker memory reported so far kept."""

    def __init__(self, sink: _RowSink, bar: ProgressBar) -> None:
        self.ordered, self.bar, self.worker_rss = InJobOrder(sink.take), bar, 0.0

    def done(self, job: int, result: tuple[list[dict], float]) -> None:
        rows, rss = result
        self.worker_rss = max(self.worker_rss, rss)
        self.ordered.put(job, rows)
        self.bar.update(len(rows))


def run_campaign(runs: int, controllers: Sequence[str] = CONTROLLERS,
                 vary: Sequence[str] = VARY, duration_s: float = 25.0,
                 control_rate_hz: float = 1000.0, workers: int | None = None,
                 scheduler: str | None = None, out: str | Path | None = None,
                 campaign_seed: int = 0, chunks_per_worker: int = 2, progress: bool = True,
                 base: RunConfig | None = None, engine: str = "compiled",
                 worker_timeout_s: float = WORKER_TIMEOUT_S,
                 faults: Sequence[str] = ("none",)) -> CampaignResult:
    """Run the campaign; its rows (one dict per run, keys
    :data:`~heli_control.sim.campaign.COLUMNS`) in run order.

    ``workers``: processes on this machine (default: all cores); ``scheduler``: a Dask
    distributed scheduler address (``tcp://host:8786``) to run the chunks on instead, or
    ``"local"`` for a Dask LocalCluster of ``workers`` processes here; a scheduler without a
    worker after ``worker_timeout_s`` raises
    :class:`~heli_control.campaigns.executors.SchedulerError`. With ``out``, the rows go
    to results.csv there as they come (not kept: ``rows`` is None), then summary.json and
    errors.png; without it they are returned. ``engine``: see :mod:`heli_control.sim.campaign`.
    ``faults``: the catalogue's faults every draw is flown with (``none``: fault-free).
    """
    check_campaign(controllers, faults, engine)
    base = base or RunConfig.from_files(duration_s=duration_s, control_rate_hz=control_rate_hz)
    draws_ = draws(runs, vary, campaign_seed)
    workers = workers or os.cpu_count() or 1
    jobs = [(base, c, f, ch, engine) for c, f, ch in
            plan_jobs(draws_, controllers, faults, engine, workers * chunks_per_worker)]
    flown = runs * len(controllers) * len(faults)
    bar = ProgressBar(flown, progress)
    wall0 = time.perf_counter()
    with ExitStack() as stack:
        rows_out = _RowSink(out, stack)
        collector = _Collector(rows_out, bar)
        stack.callback(bar.close)
        execute(campaign_job, jobs, scheduler, workers, worker_timeout_s, collector.done,
                stack, bar.write)
    wall = time.perf_counter() - wall0
    result = CampaignResult(rows_out.tally.summary(), flown, wall,
                            {"main": peak_rss_mib(RUSAGE_SELF), "worker": collector.worker_rss},
                            rows_out.kept)
    if out is not None:
        out = Path(out)
        write_summary(out, {
            "runs": runs, "controllers": list(controllers), "faults": list(faults),
            "vary": list(vary),
            "duration_s": base.duration_s, "control_rate_hz": base.control_rate_hz,
            "workers": workers, "scheduler": scheduler, "engine": engine,
            "wall_time_s": wall, "runs_per_s": result.runs_per_s,
            "peak_rss_mib": result.peak_rss_mib, "summary": result.summary})
        plot_summary(rows_out.tally, out / "errors.png")
    return result
