"""`vospoof-companion audit`: every flight of a fleet judged by replay, in parallel, into one table.

Discovery finds the flights, each becomes a `FlightJob`, a runner (local pool or Dask) judges them, and
the rows go to audit.csv and audit.html in --out, beside each flight's own replay outputs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vospoof_companion.audit.discovery import discover
from vospoof_companion.audit.job import FlightJob, JobResult
from vospoof_companion.audit.page import write_page
from vospoof_companion.audit.runners import run_dask, run_local
from vospoof_companion.audit.table import FlightRow, ordered, write_csv
from vospoof_companion.config.loader import load_config, load_layers

EXIT_CLEAN, EXIT_DECLARED, EXIT_NOT_JUDGED = 0, 1, 2


@dataclass
class AuditResult:
    rows: list[FlightRow]  # in the table's order: declared, could not be judged, clean
    replayed: int  # flights replayed by this run
    reused: int  # flights whose row from an earlier run was reused (same inputs, same config)

    @property
    def exit_code(self) -> int:
        """2 when any flight could not be judged (the audit is incomplete), else 1 when any declared."""
        if any(r.error for r in self.rows) or not self.rows:
            return EXIT_NOT_JUDGED
        return EXIT_DECLARED if any(r.declared for r in self.rows) else EXIT_CLEAN


def run_audit(
    paths: list[Path],
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    config: Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    plots: bool = True,
    time_limit_s: float = 3600.0,
    progress: Callable[[int, int], None] | None = None,
) -> AuditResult:
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    if not time_limit_s > 0:
        raise ValueError(f"--flight-time-limit must be > 0 seconds, got {time_limit_s}")
    load_layers(load_config(), config, overrides)  # a bad --config or --set fails here, not per flight
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        FlightJob(
            f,
            out,
            config.resolve() if config else None,
            tuple((overrides or {}).items()),
            plots,
            time_limit_s,
        )
        for f in discover(paths)
    ]
    # longest first (by video size): the last flight to finish is a short one, so the workers end together
    jobs.sort(key=lambda j: -_size(j.flight.video))
    results: list[JobResult] = []
    runner = run_dask(jobs, scheduler) if scheduler else run_local(jobs, workers or os.cpu_count() or 1)
    for r in runner:
        results.append(r)
        if progress:
            progress(len(results), len(jobs))
    rows = ordered([r.row for r in results])
    write_csv(out / "audit.csv", rows)
    write_page(out / "audit.html", rows, f"Fleet audit: {', '.join(p.name or str(p) for p in paths)}")
    return AuditResult(rows, sum(r.replayed for r in results), sum(r.reused for r in results))


def _size(p: Path | None) -> int:
    try:
        return p.stat().st_size if p else 0
    except OSError:
        return 0
