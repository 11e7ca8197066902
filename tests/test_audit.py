"""The fleet audit on a simulated fleet: a dozen flights with and without attacks and broken ones, judged
by replay in one process, a pool of two and a Dask LocalCluster into the same audit.csv; a re-run that
replays nothing; the page read back from the DOM of a real headless browser."""

from __future__ import annotations

import csv
import logging
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest
from vospoof_companion.audit.audit import AuditResult, run_audit
from vospoof_companion.audit.discovery import discover
from vospoof_companion.audit.runners import warn_malloc_trim
from vospoof_companion.audit.table import Declaration, FlightRow
from vospoof_companion.cli import main

from fleet import ATTACKED, BROKEN, FLIGHTS, RUN, make_fleet

ONSET_UNIX_S = 1780308000.0 + 20.0  # the fleet's attacks begin 20 s after the simulated start
FLIGHT_COUNT = len(FLIGHTS) + 2 + len(BROKEN)  # and the pair by stem, and the run directory
REPLAYABLE = FLIGHT_COUNT - 1  # all but the tlog without a video


@pytest.fixture(scope="session")
def fleet(tmp_path_factory) -> Path:
    return make_fleet(tmp_path_factory.mktemp("audit"))


@pytest.fixture(scope="session")
def audit_one(fleet, tmp_path_factory) -> tuple[Path, int]:
    """The CLI, a pool of two workers: the reference every other run must reproduce byte for byte.
    Without plots (three quarters of a flight's time here); `test_plots_...` draws them for one flight."""
    out = tmp_path_factory.mktemp("audit_w2")
    code = main(["audit", str(fleet), "--out", str(out), "--workers", "2", "--no-plots"])
    return out, code


def read_rows(csv_path: Path) -> list[dict[str, str]]:
    with csv_path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.realtime
def test_every_flight_is_a_row_attacks_declared_clean_flights_quiet_broken_ones_say_why(audit_one):
    out, code = audit_one
    assert code == 2  # some flights could not be judged
    rows = {r["flight"].removeprefix("fleet/"): r for r in read_rows(out / "audit.csv")}
    clean = {rel for rel, _, _ in FLIGHTS} - ATTACKED | {"drone3/loose/pair"}
    assert set(rows) == clean | ATTACKED | set(BROKEN)
    for rel in ATTACKED:
        r = rows[rel]
        assert r["error"] == "" and int(r["declarations"]) >= 1, rel
        first = r["declared_at"].split("; ")[0]  # "2026-06-01T10:00:18.0Z at -35.361815 149.165235 (...)"
        assert first.startswith("2026-06-01T10:00:")
        assert ONSET_UNIX_S - 10 <= 1780308000.0 + float(first[17:21]) <= ONSET_UNIX_S + 15, first
        lat, lon = (float(v) for v in first.split(" at ")[1].split(" (")[0].split())
        assert lat == pytest.approx(-35.3618, abs=0.001) and lon == pytest.approx(149.1652, abs=0.001)
    for rel in clean:
        r = rows[rel]
        assert r["error"] == "" and r["declarations"] == "0" and r["declared_at"] == "", rel
        assert float(r["judged_share"]) == 1.0
        assert float(r["max_sedcp"]) < float(r["threshold_sedcp"])
        assert float(r["max_course_cusum"]) < float(r["threshold_course_cusum"])
    for rel, words in BROKEN.items():
        assert words in rows[rel]["error"].lower(), (rel, rows[rel]["error"])
        assert rows[rel]["declarations"] == ""
    good = rows["drone1/clean-north"]
    assert good["vehicle"] == "system 1 (quadrotor)" and good["start_utc"] == "2026-06-01T10:00:00.1Z"
    assert 38 < float(good["duration_s"]) < 50 and 380 < float(good["distance_m"]) < 440
    assert float(good["vo_degraded_share"]) == 0.0 and good["gps_latency_s"] == "0.100"
    assert good["time_base"] == "system_time"
    # a straight line does not turn the camera enough to align its clock; a recorded run says it itself
    assert good["clock_offset_s"] == "" and good["clock_offset"].startswith("unknown: the camera turned")
    assert rows[RUN]["clock_offset"] == "recorded" and abs(float(rows[RUN]["clock_offset_s"])) < 0.05
    # each judged flight's replay outputs in its own folder
    assert (out / "fleet/drone1/redirection/events.jsonl").is_file()


def test_plots_are_drawn_per_flight_and_shown_on_the_page(fleet, tmp_path):
    result = run_audit([fleet / "drone1" / "redirection"], tmp_path, workers=1)
    assert result.replayed == 1
    for name in ("report.png", "track.png"):
        assert (tmp_path / "redirection" / name).stat().st_size > 1000
        assert f"redirection/{name}" in (tmp_path / "audit.html").read_text()
    if CHROMIUM.is_file():  # and the browser shows them as the row's links
        page = rendered(tmp_path / "audit.html", "", tmp_path / "profile")
        [(_, _, links)] = page.rows
        assert [Path(p).name for p in links] == ["report.png", "track.png"]
        assert all((tmp_path / p).is_file() for p in links)


def test_table_order_is_declared_then_not_judged_then_clean(audit_one):
    rows = read_rows(audit_one[0] / "audit.csv")
    kinds = ["declared" if r["declared_at"] else "error" if r["error"] else "clean" for r in rows]
    assert kinds == sorted(kinds, key=["declared", "error", "clean"].index)
    assert kinds.count("declared") == len(ATTACKED) and kinds.count("error") == len(BROKEN)


@pytest.mark.realtime
def test_the_same_rows_from_one_worker_a_pool_and_a_dask_local_cluster(fleet, audit_one, tmp_path, caplog):
    """...and workers started with Dask's default MALLOC_TRIM_THRESHOLD_ are named, with the fix. One
    worker and the cluster each judge a part of the fleet (each part one flight of each kind: declared,
    clean, broken; the cluster's declared one a run directory), against the pool's rows for the same
    flights."""
    distributed = pytest.importorskip("distributed")
    pooled = {r["flight"]: r for r in read_rows(audit_one[0] / "audit.csv")}

    def same_rows(out: Path) -> None:
        for row in read_rows(out / "audit.csv"):
            same = [r for f, r in pooled.items() if f.endswith("/" + row["flight"])]
            assert len(same) == 1 and {**same[0], "flight": row["flight"]} == row, row["flight"]

    part = [
        fleet / "drone1" / "clean-north",
        fleet / "drone1" / "redirection",
        fleet / "drone3" / "corrupt-video",
    ]
    alone = run_audit(part, tmp_path / "w1", workers=1, plots=False)
    assert alone.replayed == 3 and [r.declared for r in alone.rows] == [True, False, False]
    same_rows(tmp_path / "w1")
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            memory_limit="1.5GiB",
        ) as cluster,
        caplog.at_level(logging.WARNING, logger="vospoof_companion.audit.runners"),
    ):
        part = [fleet / "drone2" / "clean-low", fleet / "drone3" / "no-gps", fleet / RUN]
        on_dask = run_audit(part, tmp_path / "dask", scheduler=cluster.scheduler_address, plots=False)
    assert on_dask.replayed == 3 and [r.declared for r in on_dask.rows] == [True, False, False]
    same_rows(tmp_path / "dask")
    said = [r.getMessage() for r in caplog.records if r.name == "vospoof_companion.audit.runners"]
    assert len(said) == 1 and said[0].startswith("2 of 2 Dask workers run with MALLOC_TRIM_THRESHOLD_=")
    assert "pre-spawn-environ.MALLOC_TRIM_THRESHOLD_: null" in said[0]


def test_workers_without_malloc_trim_are_not_warned_about(caplog):
    with caplog.at_level(logging.WARNING, logger="vospoof_companion.audit.runners"):
        warn_malloc_trim({"tcp://127.0.0.1:1": None, "tcp://127.0.0.1:2": None})
        assert not caplog.records
        warn_malloc_trim({"tcp://127.0.0.1:1": None, "tcp://127.0.0.1:2": "65536"})
    assert [r.getMessage().startswith("1 of 2 Dask workers run with MALLOC_") for r in caplog.records] == [
        True
    ]


@pytest.mark.realtime
def test_a_rerun_replays_nothing_and_a_new_flight_only_that(fleet, audit_one, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(audit_one[0], out)
    again = run_audit([fleet], out, workers=2, plots=False)
    assert again.replayed == 0 and again.reused == REPLAYABLE
    assert (out / "audit.csv").read_bytes() == (audit_one[0] / "audit.csv").read_bytes()
    # the next evening: one more flight
    more = tmp_path / "fleet"
    shutil.copytree(fleet, more)
    shutil.copytree(fleet / "drone1" / "clean-north", more / "drone4" / "new-flight")
    nightly = run_audit([more], out, workers=2, plots=False)
    assert nightly.replayed == 1 and nightly.reused == REPLAYABLE
    assert "fleet/drone4/new-flight" in [r.flight_id for r in nightly.rows]


@pytest.mark.realtime
def test_a_different_config_replays_again_the_same_config_does_not(fleet, tmp_path):
    flight = fleet / "drone1" / "redirection"
    stricter = {"detector.thresholds.sedcp": 0.5}
    first = run_audit([flight], tmp_path, workers=1, overrides=stricter, plots=False)
    assert first.replayed == 1 and first.rows[0].declared
    changed = run_audit([flight], tmp_path, workers=1, plots=False)
    same = run_audit([flight], tmp_path, workers=1, plots=False)
    assert changed.replayed == 1 and same.replayed == 0 and same.reused == 1
    peaks = {p.measure: p for p in changed.rows[0].peaks}
    assert peaks["sedcp"].threshold == 0.31 and (peaks["sedcp"].largest or 0.0) > 0.31


@pytest.mark.realtime
def test_cli_exit_codes_and_errors(fleet, tmp_path, capsys):
    clean = [str(fleet / "drone1" / "clean-north"), str(fleet / "drone1" / "clean-east")]
    assert main(["audit", *clean, "--out", str(tmp_path / "clean"), "--workers", "2", "--no-plots"]) == 0
    assert "2 flights: 0 with spoofing declared, 0 could not be judged, 2 clean" in capsys.readouterr().out
    assert main(["audit", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x")]) == 2
    assert main(["audit", clean[0], "--out", str(tmp_path / "x"), "--workers", "0"]) == 2
    assert main(["audit", clean[0], "--out", str(tmp_path / "x"), "--set", "detector.bogus=1"]) == 2
    declared = FlightRow("a", "a.tlog", declarations=(Declaration(1.0, 0.0, 0.0, ("sedcp",)),))
    assert AuditResult([declared, FlightRow("b", "b.tlog")], 1, 0).exit_code == 1
    assert AuditResult([declared, FlightRow("c", "c.tlog", error="no video")], 1, 0).exit_code == 2


def test_discovery_finds_flight_directories_pairs_by_stem_and_single_tlogs(fleet):
    ids = [f.flight_id for f in discover([fleet])]
    assert ids == sorted(ids) and len(ids) == FLIGHT_COUNT and f"fleet/{RUN}" in ids
    pair = next(f for f in discover([fleet / "drone3" / "loose"]) if f.flight_id == "loose/pair")
    assert pair.video and pair.video.name == "pair.avi" and pair.config and pair.config.name == "pair.yaml"
    assert pair.frame_times and pair.frame_times.name == "pair.times.csv"
    [one] = discover([fleet / "drone1" / "velocity"])
    assert one.flight_id == "velocity" and one.config and one.config.name == "replay.yaml"
    [tlog] = discover([fleet / "drone3" / "loose" / "pair.tlog"])
    assert tlog.flight_id == "pair" and tlog.video == pair.video
    with pytest.raises(ValueError, match="share the output folder"):
        discover([fleet / "drone1" / "velocity", fleet / "drone1" / "velocity"])
    with pytest.raises(FileNotFoundError):
        discover([fleet / "nope"])


CHROMIUM = Path("/usr/bin/chromium")


class TableReader(HTMLParser):
    """The rows of the page's table as the browser left them: (tr class, cell texts, link targets)."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[tuple[str, list[str], list[str]]] = []
        self.header: list[str] = []
        self._cell: list[str] | None = None
        self._in_head = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "thead":
            self._in_head = True
        elif tag == "tr" and not self._in_head:
            self.rows.append((a.get("class", ""), [], []))
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "a" and self.rows and not self._in_head:
            self.rows[-1][2].append(a["href"])

    def handle_endtag(self, tag):
        if tag == "thead":
            self._in_head = False
        elif tag in ("td", "th") and self._cell is not None:
            text = "".join(self._cell)
            (self.header if self._in_head else self.rows[-1][1]).append(text)
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def rendered(page: Path, fragment: str, profile: Path) -> TableReader:
    """The DOM after the page's script ran, from Debian's chromium, headless, offline."""
    dom = subprocess.run(
        [
            str(CHROMIUM),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--dump-dom",
            page.as_uri() + fragment,
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    reader = TableReader()
    reader.feed(dom)
    return reader


@pytest.mark.skipif(not CHROMIUM.is_file(), reason="Debian's chromium is not installed (.ci/run installs it)")
def test_the_page_in_a_headless_browser_shows_audit_csv_and_sorts_by_a_clicked_column(audit_one, tmp_path):
    out = audit_one[0]
    with (out / "audit.csv").open(newline="") as f:
        header, *rows = list(csv.reader(f))
    page = rendered(out / "audit.html", "", tmp_path / "profile")
    assert page.header == [*header, "plots"]
    assert [cells[:-1] for _, cells, _ in page.rows] == rows  # same text, same order: declared first
    kinds = [kind for kind, _, _ in page.rows]
    assert kinds[: len(ATTACKED)] == ["declared"] * len(ATTACKED)
    # the reference audit draws no plots, so no row links any (a plotted page: `test_plots_...`)
    assert all(links == [] for _, _, links in page.rows)
    # the inline script sorts: the page opened sorted by duration, longest first, empty cells last
    by_duration = rendered(out / "audit.html", "#sort=-duration_s", tmp_path / "profile")
    col = header.index("duration_s")
    shown = [cells[col] for _, cells, _ in by_duration.rows]
    durations = [float(v) for v in shown if v]
    assert durations == sorted(durations, reverse=True) and durations[0] > durations[-1]
    assert shown[len(durations) :] == [""] * (len(shown) - len(durations))
    assert sorted(cells[:-1] for _, cells, _ in by_duration.rows) == sorted(rows)
