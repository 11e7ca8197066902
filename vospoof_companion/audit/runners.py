"""Where the flights are judged: a local process pool, or a Dask distributed cluster.

Both run the same `judge_flight` on the same `FlightJob`s and yield each `JobResult` as it completes (the
order of completion does not matter: the table is sorted afterwards). A worker that dies takes only its
flight with it: that flight becomes a row with the reason, and the audit goes on.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed

from vospoof_companion.audit.job import FlightJob, JobResult, judge_flight
from vospoof_companion.audit.table import FlightRow

log = logging.getLogger(__name__)
MALLOC_TRIM = "MALLOC_TRIM_THRESHOLD_"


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
        warn_malloc_trim(client.run(malloc_trim_threshold))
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


def malloc_trim_threshold() -> str | None:
    """This process's MALLOC_TRIM_THRESHOLD_ (run on each Dask worker)."""
    return os.environ.get(MALLOC_TRIM)


def warn_malloc_trim(by_worker: dict[str, str | None]) -> None:
    """Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536 by default, to hand freed memory back
    to the system. Setting it also fixes glibc's mmap threshold at 128 KiB, so every video frame a
    replay decodes is a fresh mmap, zero-filled page by page and unmapped when freed: 33 times the page
    faults, and the benchmark's fleet took 30 % longer on such a cluster (docs/audit.md). Said once
    per audit, with the fix."""
    trimmed = sorted(w for w, v in by_worker.items() if v is not None)
    if trimmed:
        log.warning(
            "%d of %d Dask workers run with %s=%s, which makes replays slower (30 %% in docs/audit.md); "
            "start them with the Dask config distributed.nanny.pre-spawn-environ.%s: null",
            len(trimmed),
            len(by_worker),
            MALLOC_TRIM,
            by_worker[trimmed[0]],
            MALLOC_TRIM,
        )
