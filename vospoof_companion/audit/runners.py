"""Where the flights are judged: a local process pool, or a Dask distributed cluster.

Both run the same `judge_flight` on the same `FlightJob`s and yield each `JobResult` as it completes (the
order of completion does not matter: the table is sorted afterwards). A worker that dies takes only its
flight with it: that flight becomes a row with the reason, and the audit goes on.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed

from vospoof_companion.audit.job import FlightJob, JobResult, judge_flight
from vospoof_companion.audit.table import FlightRow


def run_local(jobs: list[FlightJob], workers: int) -> Iterator[JobResult]:
    """A pool of `workers` processes. Spawned, not forked: a worker starts clean, whatever threads the
    parent runs (a Dask client, a test's cluster); the cost is an import per worker, once."""
    if not jobs:
        return
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool:
        futures = {pool.submit(judge_flight, j): j for j in jobs}
        for fut in as_completed(futures):
            yield _result(fut, futures[fut])


def run_dask(jobs: list[FlightJob], scheduler: str) -> Iterator[JobResult]:
    """The flights as tasks of the Dask cluster at `scheduler` (tcp://host:8786). Every worker must see
    the fleet and --out at the same paths (a shared file system): jobs carry absolute paths."""
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as e:
        raise RuntimeError(
            "--scheduler needs Dask distributed: pip install 'vospoof-companion[fleet]'"
        ) from e
    if not jobs:
        return
    with Client(scheduler, timeout="30s", set_as_default=False) as client:
        futures = client.map(judge_flight, jobs, pure=False)
        by_key = {f.key: j for f, j in zip(futures, jobs, strict=True)}
        for fut in dask_completed(futures, loop=client.loop):
            job = by_key[fut.key]
            try:
                yield fut.result()
            except Exception as e:  # a lost worker (KilledWorker) loses one flight, not the audit
                yield _lost(job, e)


def _result(fut: Future[JobResult], job: FlightJob) -> JobResult:
    try:
        return fut.result()
    except Exception as e:  # BrokenProcessPool: the worker died (out of memory, a signal)
        return _lost(job, e)


def _lost(job: FlightJob, e: BaseException) -> JobResult:
    f = job.flight
    return JobResult(FlightRow(f.flight_id, str(f.tlog), error=f"worker lost: {type(e).__name__}: {e}"))
