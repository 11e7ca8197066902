"""The fleet audit against flights made to break it: a SYSTEM_TIME of 2^63 us, a worker killed as the
OOM killer would, a FIFO and a link to /dev/zero in a run directory, a flight slower than the time limit,
and folder names that are a script link or a spreadsheet formula. Real files, real worker processes;
one small simulated flight, copied."""

from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from vospoof_companion.audit.audit import run_audit
from vospoof_companion.mavlink.tlog import TlogWriter, read_tlog
from vospoof_companion.replay.log_data import load_log
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

from fleet import SMALL, _as_run, kill_a_worker_while_busy


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    """A short clean flight directory (flight.tlog, camera.avi + times, replay.yaml)."""
    sc = load_scenario("clean", {**SMALL, "flight.legs": [[0.0, 200.0]]})
    out = simulate(sc, tmp_path_factory.mktemp("flight") / "f").out_dir
    shutil.rmtree(out / "replay", ignore_errors=True)
    return out


def copies(flight: Path, fleet: Path, names: list[str]) -> Path:
    for n in names:
        shutil.copytree(flight, fleet / n, ignore=shutil.ignore_patterns("replay", "truth*"))
    return fleet


def rows(out: Path) -> list[dict[str, str]]:
    with (out / "audit.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def with_system_time(src: Path, dst: Path, usec: int) -> None:
    """The same log, every SYSTEM_TIME claiming `usec`."""
    with TlogWriter(dst, 1, 1) as w:
        for t, msg in read_tlog(src):
            if msg.get_type() == "SYSTEM_TIME":
                msg.time_unix_usec = usec
            w.mav.srcSystem, w.mav.srcComponent = msg.get_srcSystem(), msg.get_srcComponent()
            w.write(t, msg)


def test_a_system_time_of_2_63_us_is_refused_and_the_table_is_written(flight, tmp_path):
    fleet = copies(flight, tmp_path / "fleet", ["good", "crafted"])
    with_system_time(flight / "flight.tlog", fleet / "crafted" / "flight.tlog", 2**63)
    data = load_log(fleet / "crafted" / "flight.tlog")
    assert data.timebase.rejected > 0 and data.timebase.source == "reception"
    a = run_audit([fleet], tmp_path / "out", workers=1, plots=False)
    got = {r["flight"]: r for r in rows(tmp_path / "out")}
    assert set(got) == {"fleet/good", "fleet/crafted"} and (tmp_path / "out" / "audit.html").is_file()
    assert got["fleet/crafted"]["start_utc"].startswith("20") and a.exit_code == 0


@pytest.mark.realtime
def test_a_killed_worker_loses_no_other_flight(flight, tmp_path):
    names = [f"f{i}" for i in range(5)]
    fleet = copies(flight, tmp_path / "fleet", names)
    done, killed = threading.Event(), list[int]()
    killer = threading.Thread(target=kill_a_worker_while_busy, args=(done, killed, tmp_path / "out"))
    killer.start()
    try:
        run_audit([fleet], tmp_path / "out", workers=2, plots=False)
    finally:
        done.set()
        killer.join()
    assert killed, "no worker was killed"
    got = rows(tmp_path / "out")
    assert sorted(r["flight"] for r in got) == [f"fleet/{n}" for n in names]
    assert [r["error"] for r in got] == [""] * len(names)  # the killed flight judged again, alone


def test_a_fifo_and_a_link_to_dev_zero_in_a_run_directory_do_not_hang_the_audit(flight, tmp_path):
    run = tmp_path / "fleet" / "run-000001-20260601-100000"
    _as_run(flight, run)
    (run / "video-0001.avi").symlink_to("/dev/zero")
    os.mkfifo(run / "video-0001.times.csv")
    os.mkfifo(run / "video-0002.avi")
    cmd = [sys.executable, "-m", "vospoof_companion", "audit", str(tmp_path / "fleet")]
    cmd += ["--out", str(tmp_path / "out"), "--workers", "1", "--no-plots"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    [row] = rows(tmp_path / "out")
    assert row["error"] == "" and row["windows"] != "0"
    events = (tmp_path / "out" / row["flight"] / "events.jsonl").read_text()
    assert '"file": "video-0001.avi"' in events and '"file": "video-0002.avi"' in events


def test_a_flight_over_the_time_limit_is_a_row_saying_so(flight, tmp_path):
    fleet = copies(flight, tmp_path / "fleet", ["slow"])
    a = run_audit([fleet], tmp_path / "out", workers=1, plots=False, time_limit_s=0.05)
    assert a.exit_code == 2
    [row] = rows(tmp_path / "out")
    assert "took longer than 0.05 s" in row["error"]


def test_folder_names_are_neither_script_links_nor_formulas(flight, tmp_path):
    from urllib.parse import unquote

    names = ["javascript:alert(document.domain)", '=HYPERLINK("x")']
    fleet = copies(flight, tmp_path / "fleet", names)
    run_audit([fleet / n for n in names], tmp_path / "out", workers=1, plots=True)  # ids are the names
    page = (tmp_path / "out" / "audit.html").read_text()
    links = re.findall(r'(?:href|src)="([^"]*)"', page)
    assert len(links) == 8 and all(u.startswith("./") and ":" not in u for u in links), links
    assert all((tmp_path / "out" / unquote(u)).is_file() for u in links)
    got = rows(tmp_path / "out")
    assert sorted(r["flight"] for r in got) == sorted(("'" + n) if n[0] in "=-" else n for n in names)
    assert not any(c.startswith(("=", "+", "-", "@")) for r in got for c in r.values() if c)
