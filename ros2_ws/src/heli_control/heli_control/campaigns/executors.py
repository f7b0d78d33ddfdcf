"""Jobs run in this process, on a pool of local processes or on Dask, each result handed on as
it finishes, and handed on again in job order."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import ExitStack, contextmanager
from typing import Any, Callable, Sequence

#: ``scheduler`` value for a Dask LocalCluster of ``workers`` processes on this machine.
LOCAL_SCHEDULER = "local"
#: How long a campaign waits for the first worker of a Dask scheduler before it gives up (s).
WORKER_TIMEOUT_S = 60.0


class SchedulerError(RuntimeError):
    """A Dask scheduler that cannot run the campaign (unreachable, or no worker joined)."""


@contextmanager
def dask_client(scheduler: str, workers: int, worker_timeout_s: float, say):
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


def execute(job: Callable, jobs: Sequence[tuple], scheduler: str | None, workers: int,
            worker_timeout_s: float, done: Callable[[int, Any], None], stack: ExitStack,
            say: Callable[[str], None]) -> None:
    """``job(*args)`` for every ``args`` of ``jobs``, on Dask (``scheduler``: see
    :func:`dask_client`; ``say`` tells of the wait for workers), in this process (one worker)
    or on a pool of ``workers`` processes; ``done(index in jobs, result)`` as each finishes.
    The Dask client lives as long as ``stack``."""
    if scheduler:
        from dask.distributed import as_completed as dask_completed
        client = stack.enter_context(dask_client(scheduler, workers, worker_timeout_s, say))
        futures = {client.submit(job, *args, pure=False): i for i, args in enumerate(jobs)}
        for fut in dask_completed(futures):
            done(futures[fut], fut.result())
            fut.release()
    elif workers == 1:
        for i, args in enumerate(jobs):
            done(i, job(*args))
    else:
        with ProcessPoolExecutor(workers) as pool:
            futures = {pool.submit(job, *args): i for i, args in enumerate(jobs)}
            for fut in as_completed(futures):
                done(futures.pop(fut), fut.result())


class InJobOrder:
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
