"""A recorded run directory read back after what a companion's card goes through: a power cut that
tears the last row, a segment that cannot be read, a corrupt manifest or config, and a replay told to
write over the run's own record. Real files in tmp dirs, a flight simulated small."""

import json
import shutil
from pathlib import Path

import pytest
from vospoof_companion.cli import main
from vospoof_companion.config.loader import ConfigError, load_config
from vospoof_companion.replay.replay import replay, summary
from vospoof_companion.replay.run_dir import RecordedVideo, RunDirError, load_run
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

from fleet import SMALL, _as_run


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A short clean flight laid out as the daemon records a run (one segment)."""
    root = tmp_path_factory.mktemp("run")
    sc = load_scenario("clean", {**SMALL, "flight.legs": [[0.0, 300.0]]})
    flight = simulate(sc, root / "flight").out_dir
    run = root / "run-000001-20260601-100000"
    _as_run(flight, run)
    return run


@pytest.fixture
def run(recorded, tmp_path) -> Path:
    copy = tmp_path / recorded.name
    shutil.copytree(recorded, copy)
    return copy


def frames_of(run: Path) -> tuple[int, RecordedVideo]:
    width, height = int(SMALL["camera.width"]), int(SMALL["camera.height"])  # type: ignore[call-overload]
    src = RecordedVideo(load_run(run), width, height, width)  # the fleet's flights, decoded as recorded
    n = sum(1 for _ in src.frames())
    src.close()
    return n, src


def test_a_torn_last_row_keeps_everything_before_it(run):
    whole, _ = frames_of(run)
    times = run / "video-0000.times.csv"
    text = times.read_text()
    times.write_text(text[: len(text) - 25])  # a power cut inside the last row
    avi = run / "video-0000.avi"
    avi.write_bytes(avi.read_bytes()[:-3000])  # ... and inside the last frame
    tlog = run / "flight.tlog"
    tlog.write_bytes(tlog.read_bytes()[:-9])  # ... and the tlog's last record
    n, src = frames_of(run)
    assert whole - 2 <= n < whole  # the torn row (and frame) only: not the whole segment
    assert [s.file for s in src.skipped][:1] == ["video-0000.times.csv"]
    assert "torn" in src.skipped[0].why


def test_every_file_skipped_is_named_in_the_summary_and_the_events(run, tmp_path):
    shutil.copy(run / "video-0000.avi", run / "video-0001.avi")
    (run / "video-0001.times.csv").write_text("frame,time_unix_s\n0,")  # torn before its first time
    cfg = load_config(run / "config.yaml")
    r = replay(run, cfg, tmp_path / "out", show_progress=False, plots=False)
    assert [s.file for s in r.skipped] == ["video-0001.avi"]
    assert "NOT ALL REPLAYED video-0001.avi: skipped:" in summary(r)
    lines = [json.loads(x) for x in (tmp_path / "out" / "events.jsonl").read_text().splitlines()]
    skipped = [e for e in lines if e["type"] == "input_skipped"]
    assert [e["file"] for e in skipped] == ["video-0001.avi"] and "no frame times" in skipped[0]["why"]


def test_replay_refuses_to_write_over_the_runs_own_record(run, tmp_path, caplog):
    (run / "windows.csv").write_text("live\n")
    assert main(["replay", str(run), "--out", str(run), "--no-plots"]) == 2
    assert (run / "windows.csv").read_text() == "live\n"
    assert "is the run directory itself" in caplog.text
    linked = tmp_path / "links"
    linked.mkdir()
    (linked / "windows.csv").symlink_to(run / "windows.csv")
    assert main(["replay", str(run), "--out", str(linked), "--no-plots"]) == 2
    assert (run / "windows.csv").read_text() == "live\n"


@pytest.mark.parametrize("manifest", ["[1, 2]", '"run"', "[" * 3000 + "]" * 3000, '{"tlog": "../x"}'])
def test_a_corrupt_manifest_is_a_clear_error(run, manifest):
    (run / "run.json").write_text(manifest)
    with pytest.raises(RunDirError, match=r"run\.json"):
        load_run(run)


def test_a_config_nested_thousands_deep_is_a_clear_error(run, caplog):
    (run / "config.yaml").write_text("camera: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(ConfigError, match="nested too deep"):
        load_config(run / "config.yaml")
    assert main(["replay", str(run), "--out", str(run.parent / "o"), "--no-plots"]) == 2
    assert "nested too deep" in caplog.text
