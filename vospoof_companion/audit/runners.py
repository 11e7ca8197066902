"""Where the flights are judged: a local process pool, or a Dask distributed cluster.

Both run the same tasks and yield each result as it completes (the order of completion does not matter:
the audit's table is sorted afterwards). A task is anything with the `Task` protocol: the audit's
`FlightJob` (`judge_flight`), or a benchmark's flight (benchmarks/campaign.py), so there is one pool and
one cluster client for both. A worker that dies takes only its flight with it: that flight becomes a
result with the reason (`Task.failed`), and the run goes on.

A local worker killed (the OOM killer, a signal) breaks the whole pool, and every flight still pending
in it fails with it. So each worker says which flight it starts; after a break, the flights that never
started go to a fresh pool, and those that were running are judged again one at a time, each alone in a
pool of its own: one that kills its worker there is the one that does, and only it is lost. A local
worker also holds each flight to its `Task.time_limit_s` (a FIFO or /dev/zero among its files would
otherwise hang it).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
from collections import Counter, deque
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Generic, Protocol, TypeVar

log = logging.getLogger(__name__)
MALLOC_TRIM = "MALLOC_TRIM_THRESHOLD_"
R = TypeVar("R")
R_co = TypeVar("R_co", covariant=True)


class Task(Protocol[R_co]):
    """One unit of work a runner hands a worker: picklable, reads and writes only files, never raises
    for bad input (its result says why)."""

    @property
    def key(self) -> str:
        """Unique among the run's tasks (the flight's id): how a broken pool tells which had started."""
        ...

    @property
    def time_limit_s(self) -> float:
        """A local worker stops the task after this long."""
        ...

    def run(self) -> R_co: ...

    def failed(self, reason: str, ran: bool) -> R_co:
        """The result of a task that could not finish: its worker was lost, or it ran out of time
        (`ran`: it was started in this run)."""
        ...


def run_local(jobs: Sequence[Task[R]], workers: int) -> Iterator[R]:
    """Pools of `workers` processes, a fresh one after a worker is killed (see above). Spawned, not
    forked: a worker starts clean, whatever threads the parent runs (a Dask client, a test's cluster);
    the cost is an import per worker, once per pool."""
    waiting, suspects = list(jobs), deque[Task[R]]()
    breaks: Counter[str] = Counter()  # pools broken under a flight before it said it started
    while waiting or suspects:
        alone = bool(suspects)
        batch = [suspects.popleft()] if alone else waiting
        broken = _Broken[R]()
        yield from _pool(batch, 1 if alone else workers, broken)
        if alone and broken.started:  # it killed its worker with nothing beside it: it is the one
            yield _lost(batch[0], broken.error or BrokenProcessPool("the worker was killed"))
            continue
        breaks.update(j.key for j in broken.not_started)
        suspects += broken.started + [j for j in broken.not_started if breaks[j.key] >= 3]
        waiting = [j for j in broken.not_started if breaks[j.key] < 3] if not alone else waiting


class _Broken(Generic[R]):
    """What a broken pool left: the flights it had started (suspects) and those it never started."""

    def __init__(self) -> None:
        self.started: list[Task[R]] = []
        self.not_started: list[Task[R]] = []
        self.error: BaseException | None = None


def _pool(batch: list[Task[R]], workers: int, broken: _Broken[R]) -> Iterator[R]:
    """One pool over `batch`: every result, and in `broken` the flights a killed worker left undone."""
    if not batch:
        return
    ctx = multiprocessing.get_context("spawn")
    started_q = ctx.SimpleQueue()  # written before the flight starts, unbuffered: survives a SIGKILL
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(batch)),
        mp_context=ctx,
        initializer=_worker_init,
        initargs=(started_q,),
    )
    with pool:
        futures = {pool.submit(_judge_in_worker, j): j for j in batch}
        undone: list[Task[R]] = []
        for fut in as_completed(futures):
            job = futures[fut]
            try:
                yield fut.result()
            except BrokenProcessPool as e:
                broken.error = e
                undone.append(job)
            except Exception as e:  # the pickling of a result, or anything else: that flight only
                yield _lost(job, e)
    started = set()
    while not started_q.empty():
        started.add(started_q.get())
    broken.started = [j for j in undone if j.key in started]
    broken.not_started = [j for j in undone if j.key not in started]


_started_q: Any = None


def _worker_init(q: Any) -> None:
    global _started_q
    _started_q = q


class FlightTimeLimit(BaseException):
    """Not an Exception: replay's own `except Exception` must not take it for a bad flight's error."""


def _judge_in_worker(job: Task[R]) -> R:
    """The task in a pool's worker: said started first, and held to its time limit."""
    if _started_q is not None:
        _started_q.put(job.key)

    def expired(signum: int, frame: Any) -> None:
        raise FlightTimeLimit(f"took longer than {job.time_limit_s:g} s (the audit's per-flight limit)")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, job.time_limit_s)
    try:
        return job.run()
    except FlightTimeLimit as e:
        return job.failed(str(e), ran=True)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_dask(jobs: Sequence[Task[R]], scheduler: str) -> Iterator[R]:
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
        futures = client.map(run_task, jobs, pure=False)
        by_key = {f.key: j for f, j in zip(futures, jobs, strict=True)}
        for fut in dask_completed(futures, loop=client.loop):
            job = by_key[fut.key]
            try:
                yield fut.result()
            except Exception as e:  # a lost worker (KilledWorker) loses one flight, not the audit
                yield _lost(job, e)


def run_task(job: Task[R]) -> R:
    """What a Dask worker runs (a module-level function: Dask pickles it by name)."""
    return job.run()


def _lost(job: Task[R], e: BaseException) -> R:
    return job.failed(f"worker lost: {type(e).__name__}: {e}", ran=False)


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
