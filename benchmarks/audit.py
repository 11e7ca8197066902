"""The fleet audit's throughput: flights judged per minute by one worker process, by a pool of two, and by
a Dask LocalCluster of two single-threaded worker processes on this machine, over the same fleet.

The fleet is the tests' simulated one (tests/fleet.py: 320x240 at 5 frames a second, about 44 s of flight
each, half of them attacked), copied `--copies` times, with report.png and track.png drawn as the audit
does by default. Each run starts from an empty --out (nothing reused). A local pool is started by each
audit (its spawn and imports are counted, as a user pays them); each Dask cluster is started, and judges
the fleet once untimed, before timing, as a real cluster would already be running with its workers'
imports done. The Dask cluster is timed twice: started as docs/audit.md says (MALLOC_TRIM_THRESHOLD_
unset in the workers), and with Dask's defaults, which set it and cost every video frame an mmap. Each
figure is the best of `--repeats` runs; every run must write the same audit.csv.

Run: python benchmarks/audit.py [--copies 2] [--repeats 2]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from vospoof_companion.audit.audit import AuditResult, run_audit
from vospoof_companion.audit.runners import MALLOC_TRIM

from fleet import make_fleet

PRE_SPAWN = "distributed.nanny.pre-spawn-environ"


def timed(run: Callable[[Path], AuditResult], work: Path, repeats: int, reference: list[bytes]) -> float:
    best = float("inf")
    for i in range(repeats):
        out = work / f"out-{len(reference)}-{i}"
        t0 = time.perf_counter()
        result = run(out)
        best = min(best, time.perf_counter() - t0)
        errors = [(r.flight_id, r.error) for r in result.rows if r.error]
        assert result.reused == 0 and not errors, errors
        csv = (out / "audit.csv").read_bytes()
        assert not reference or csv == reference[0], "audit.csv differs between runs"
        reference.append(csv)
        shutil.rmtree(out)
    return best


def timed_dask(
    fleet: Path, work: Path, repeats: int, reference: list[bytes], config: dict[str, Any]
) -> float:
    """The best of `repeats` audits on a LocalCluster of two single-threaded worker processes started
    with `config`, after one untimed audit (a running cluster's workers have imported already)."""
    import dask
    from distributed import LocalCluster

    with (
        dask.config.set(config),
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
    ):
        address = cluster.scheduler_address
        run_audit([fleet], work / "warm-up", scheduler=address)
        shutil.rmtree(work / "warm-up")
        return timed(lambda out: run_audit([fleet], out, scheduler=address), work, repeats, reference)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--copies", type=int, default=2, help="copies of the tests' fleet (9 flights each)")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        fleet = make_fleet(work, broken=False)
        for i in range(1, args.copies):
            shutil.copytree(fleet / "drone1", fleet / f"drone1-copy{i}")
            shutil.copytree(fleet / "drone2", fleet / f"drone2-copy{i}")
            shutil.copytree(fleet / "drone3", fleet / f"drone3-copy{i}")
        n = len(run_audit([fleet], work / "count", workers=2, plots=False).rows)
        shutil.rmtree(work / "count")
        csvs: list[bytes] = []
        t1 = timed(lambda out: run_audit([fleet], out, workers=1), work, args.repeats, csvs)
        t2 = timed(lambda out: run_audit([fleet], out, workers=2), work, args.repeats, csvs)
        # as docs/audit.md says to start workers; then with Dask's defaults, for comparison
        td = timed_dask(fleet, work, args.repeats, csvs, {f"{PRE_SPAWN}.{MALLOC_TRIM}": None})
        td_default = timed_dask(fleet, work, args.repeats, csvs, {})
    runs = (("workers_1", t1), ("workers_2", t2), ("dask_2", td), ("dask_2_default", td_default))
    per_min = {name: n / t * 60.0 for name, t in runs}
    print(f"{n} flights, best of {args.repeats}; the same audit.csv from all {len(csvs)} runs")
    print(f"{'runner':<52}{'seconds':>10}{'flights/min':>14}")
    for label, t, key in (
        ("local pool, --workers 1", t1, "workers_1"),
        ("local pool, --workers 2", t2, "workers_2"),
        (f"Dask LocalCluster, 2 x 1, {MALLOC_TRIM} unset", td, "dask_2"),
        ("Dask LocalCluster, 2 x 1, Dask's defaults", td_default, "dask_2_default"),
    ):
        print(f"{label:<52}{t:>10.2f}{per_min[key]:>14.1f}")
    figures = {
        "flights": n,
        "flights_per_min_workers_1": round(per_min["workers_1"], 1),
        "flights_per_min_workers_2": round(per_min["workers_2"], 1),
        "flights_per_min_dask_2": round(per_min["dask_2"], 1),
        "flights_per_min_dask_2_default": round(per_min["dask_2_default"], 1),
        "speedup_workers_2": round(t1 / t2, 2),
        "dask_overhead_pct": round((td - t2) / t2 * 100.0, 1),
        "dask_default_overhead_pct": round((td_default - t2) / t2 * 100.0, 1),
    }
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
