"""The daemon's recording on real file systems: a run directory per run, never overwritten, a quota that
deletes the oldest runs first, and a full or read-only disk that stops the recording once, loudly,
while detection goes on (a small tmpfs; skipped where this user cannot mount one)."""

import contextlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from vospoof_companion.camera.files import VideoFileSource
from vospoof_companion.camera.frames import Frame
from vospoof_companion.daemon.recording import Recorder, RecordSettings, run_dirs, take_queued
from vospoof_companion.mavlink.tlog import read_tlog

from daemon_harness import both, daemon_process, declared, run_daemon, said, small_flight, started


def settings(root: Path, **kw) -> RecordSettings:
    base = {"enabled": True, "dir": str(root), "video": True, "every_n": 1, "segment_s": 180.0, "max_mb": 0.0}
    base["min_free_mb"] = 0.0
    return RecordSettings(**{**base, **kw})


def recorder(root: Path, failures: list[str], clock=lambda: 1.8e9, **kw) -> Recorder:
    return Recorder(settings(root, **kw), {"k": 1}, (1, 191), ("test", 64, 48, 10.0), failures.append, clock)


def frames(n: int, t0: float = 1.8e9):
    rng = np.random.default_rng(0)
    for i in range(n):
        yield Frame(i, t0 + i * 0.1, rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))


def heartbeat_packet() -> bytes:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return bytes(mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav))


def test_a_run_directory_holds_everything_and_replays_as_video(tmp_path):
    failures: list[str] = []
    r = recorder(tmp_path, failures)
    run = r.start()
    assert run is not None
    for f in frames(25):
        r.frame(f, f.time_s - 1000.0)
        r.message(f.time_s, heartbeat_packet())
    r.close()
    assert failures == [] and r.stats.frames == 25 and r.stats.messages == 25
    assert json.loads((run / "run.json").read_text())["tlog"] == "flight.tlog"
    assert [m.get_type() for _, m in read_tlog(run / "flight.tlog")] == ["HEARTBEAT"] * 25
    src = VideoFileSource(run / "video-0000.avi")
    got = list(src.frames())
    src.close()
    assert len(got) == 25 and got[0].image.shape == (48, 64, 3) and got[0].jpeg is not None
    assert (
        oct(run.stat().st_mode & 0o777) == "0o750"
        and oct((run / "flight.tlog").stat().st_mode & 0o777) == "0o640"
    )
    header, first = (run / "video-0000.times.csv").read_text().splitlines()[:2]
    assert header == "frame,time_unix_s,autopilot_boot_s,tracked" and first.endswith(",1799999000.000000,1")


def test_frames_vo_passed_over_are_recorded_and_a_replay_of_the_run_passes_over_them(tmp_path):
    """`vo.max_fps`: the recording keeps every camera frame, each marked whether the live daemon
    tracked it, and the run's replay tracks exactly those (the others are not even decoded)."""
    from vospoof_companion.replay.run_dir import RecordedVideo, load_run

    r = recorder(tmp_path, [])
    run = r.start()
    assert run is not None
    for f in frames(12):
        jpeg = cv2.imencode(".jpg", f.image)[1].tobytes()
        r.frame(Frame(f.index, f.time_s, np.zeros((0, 0), np.uint8), jpeg, tracked=f.index % 3 == 0), None)
    r.close()
    assert r.stats.frames == 12
    rows = (run / "video-0000.times.csv").read_text().splitlines()[1:]
    assert [row.split(",")[-1] for row in rows] == ["1", "0", "0"] * 4
    src = RecordedVideo(load_run(run), 64, 48, 64)
    got = list(src.frames())
    assert [f.index for f in got] == [0, 3, 6, 9] and all(f.image.shape == (48, 64, 3) for f in got)


def test_two_starts_in_the_same_second_never_overwrite(tmp_path):
    runs = []
    for _ in range(2):
        r = recorder(tmp_path, [], clock=lambda: 1.8e9)  # a Pi without an RTC boots to the same clock
        runs.append(r.start())
        r.close()
    assert runs[0] != runs[1] and len(run_dirs(tmp_path)) == 2
    assert runs[0] is not None and runs[1] is not None
    assert runs[0].name < runs[1].name  # counted, not dated: the order survives a clock that repeats


def test_the_quota_deletes_the_oldest_runs_first(tmp_path):
    for _ in range(3):
        r = recorder(tmp_path, [])
        r.start()
        for f in frames(40):
            r.frame(f, None)
        r.close()
    sizes = [sum(p.stat().st_size for p in d.iterdir()) for d in run_dirs(tmp_path)]
    names = [d.name for d in run_dirs(tmp_path)]
    quota_mb = (sizes[1] + sizes[2]) / 1e6 + 0.01 + sizes[0] / 2e6  # room for two and a half runs
    failures: list[str] = []
    r = recorder(tmp_path, failures, max_mb=quota_mb)
    r.start()
    for f in frames(40):
        r.frame(f, None)
    r.close()
    left = [d.name for d in run_dirs(tmp_path)]
    assert names[0] not in left and names[1:] == left[:2] and len(left) == 3
    assert r.stats.deleted_runs == 1 and failures == []


@contextlib.contextmanager
def tmpfs(path: Path, size: str, read_only: bool = False):
    path.mkdir()
    opts = f"size={size}" + (",ro" if read_only else "")
    if (
        os.geteuid() != 0
        or subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)]).returncode
    ):
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def test_a_full_disk_stops_the_recording_once_and_loses_nothing_else(tmp_path):
    failures: list[str] = []
    with tmpfs(tmp_path / "small", "256k") as root:
        r = recorder(root, failures)
        assert r.start() is not None
        for f in frames(400):  # ~2 MB of JPEG: far more than fits
            r.frame(f, None)
            r.message(f.time_s, heartbeat_packet())
        r.close()
        assert len(failures) == 1 and "No space left" in failures[0]
        assert not r.active


def test_a_read_only_record_dir_is_said_once(tmp_path):
    failures: list[str] = []
    with tmpfs(tmp_path / "ro", "1m", read_only=True) as root:
        r = recorder(root, failures)
        assert r.start() is None
        r.frame(next(frames(1)), None)
        r.close()
    assert len(failures) == 1 and "Read-only file system" in failures[0]


@pytest.mark.realtime
def test_the_daemon_keeps_detecting_on_a_full_disk(attack, tmp_path):
    with tmpfs(tmp_path / "disk", "192k") as root:
        run = run_daemon(
            attack, tmp_path, cfg={"record.dir": str(root)}, until=both(declared, said("recording stopped"))
        )
    texts = [t for _, t in run.seen_statustexts]
    assert sum("recording stopped" in t for t in texts) == 1
    assert any("GPS SPOOFING" in t for t in texts)
    assert run.stats.declared >= 1


def test_one_corrupt_frame_in_a_video_is_skipped_and_counted(tmp_path):
    import cv2
    from vospoof_companion.camera.files import write_times_csv
    from vospoof_companion.camera.mjpeg_avi import MjpegAviWriter

    w = MjpegAviWriter(tmp_path / "v.avi", 64, 48, 10.0)
    for i in range(10):
        _, jpeg = cv2.imencode(".jpg", np.full((48, 64, 3), i * 20, np.uint8))
        w.write(os.urandom(300) if i == 4 else bytes(jpeg))  # frame 4 is garbage
    w.close()
    write_times_csv(tmp_path / "v.times.csv", [100.0 + 0.1 * i for i in range(10)])
    src = VideoFileSource(tmp_path / "v.avi")
    got = list(src.frames())
    src.close()
    assert [f.index for f in got] == [0, 1, 2, 3, 5, 6, 7, 8, 9] and src.decode_errors == 1


@pytest.mark.realtime
def test_a_killed_daemon_loses_at_most_about_a_second_of_its_tlog(short_clean, tmp_path):
    """SIGKILL (a crash, a power cut as far as the process knows): the tlog on disk reaches to within
    about a second of the kill, because it is flushed every second."""
    import signal
    import time

    p = daemon_process(short_clean, tmp_path / "runs", stderr=subprocess.PIPE, text=True)
    try:
        started(p)
        time.sleep(4.0)  # it beats its HEARTBEAT, sends to nobody, and records what it sends
        killed_at = time.time()
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
    finally:
        p.kill()
    run = run_dirs(tmp_path / "runs")[0]
    stamps = [t for t, _ in read_tlog(run / "flight.tlog")]
    assert stamps and killed_at - stamps[-1] < 2.2  # a HEARTBEAT a second, flushed every second


def test_a_run_directory_never_records_a_secret(tmp_path):
    """The signing passphrase is key material: the run says one was set, never what it was."""
    from vospoof_companion.config.loader import load_config

    cfg = load_config(overrides={"mavlink.signing_passphrase": "hunter2-very-secret"})
    failures: list[str] = []
    r = Recorder(settings(tmp_path), cfg, (1, 191), ("test", 64, 48, 10.0), failures.append, lambda: 1.8e9)
    run = r.start()
    r.close()
    assert run is not None and failures == []
    assert not any(b"hunter2" in p.read_bytes() for p in run.iterdir())
    recorded = load_config(run / "config.yaml")  # still a valid config for replay
    assert recorded["mavlink"]["signing_passphrase"] == "<set; not recorded>"
    assert cfg["mavlink"]["signing_passphrase"] == "hunter2-very-secret"  # the daemon's own is untouched


@pytest.mark.parametrize("fps", [0, -5, float("nan")])
def test_a_camera_fps_the_recorder_cannot_use_is_a_config_error(fps):
    from vospoof_companion.config.build import settings
    from vospoof_companion.config.loader import ConfigError, load_config

    with pytest.raises(ConfigError, match=r"camera\.fps"):
        settings(load_config(overrides={"camera.fps": fps}))


def test_any_failure_of_the_writer_is_said_once_and_recording_stops(tmp_path):
    """Not only OSError: a writer that raises anything stops, says so once, and is no longer active."""
    failures: list[str] = []
    camera = ("test", 64, 48, 0.0)  # as the config no longer allows: the writer itself fails
    r = Recorder(settings(tmp_path), {"k": 1}, (1, 191), camera, failures.append, lambda: 1.8e9)
    assert r.start() is not None
    for f in frames(5):
        r.frame(f, None)
    r.close()
    assert len(failures) == 1 and "fps must be > 0" in failures[0]
    assert not r.active


def test_a_segment_never_grows_past_the_avi_limit(tmp_path):
    from vospoof_companion.replay.run_dir import RecordedVideo, load_run

    failures: list[str] = []
    r = recorder(tmp_path, failures, max_segment_bytes=60_000)
    run = r.start()
    for f in frames(40):
        r.frame(f, None)
    r.close()
    assert failures == [] and run is not None
    avis = sorted(run.glob("video-*.avi"))
    assert len(avis) > 2 and all(p.stat().st_size <= 60_000 for p in avis)
    src = RecordedVideo(load_run(run), 64, 48, 320)
    assert [f.index for f in src.frames()] == list(range(40)) and src.skipped == []


def test_min_free_mb_is_kept_free_while_recording(tmp_path):
    failures: list[str] = []
    with tmpfs(tmp_path / "card", "2m") as root:
        r = recorder(root, failures, min_free_mb=1.0)
        assert r.start() is not None
        for f in frames(400):  # ~3.6 MB of JPEG: the reserve would be eaten, then the card filled
            r.frame(f, None)
        r.close()
        free_mb = shutil.disk_usage(root).free / 1e6
    assert len(failures) == 1 and "below record.min_free_mb" in failures[0], failures
    assert free_mb >= 0.7  # at most a quarter of the reserve went before it stopped


def test_an_unset_quota_is_half_the_card(tmp_path):
    failures: list[str] = []
    with tmpfs(tmp_path / "card", "4m") as root:
        r = recorder(root, failures, max_mb=None)
        assert r.start() is not None
        assert r.quota_mb() == pytest.approx(0.5 * shutil.disk_usage(root).total / 1e6)
        r.close()


@pytest.mark.realtime
def test_a_card_full_at_start_up_is_said_once_the_vehicle_is_heard(tmp_path):
    flight = small_flight(tmp_path / "f", "clean", **{"flight.legs": [[0.0, 150.0]]})
    with tmpfs(tmp_path / "disk", "256k") as root:
        with contextlib.suppress(OSError):
            (root / "filler").write_bytes(b"\0" * 400_000)  # the card is full before the daemon starts
        run = run_daemon(flight, tmp_path, cfg={"record.dir": str(root), "record.min_free_mb": 0.0})
    texts = [t for _, t in run.seen_statustexts]
    assert sum("recording stopped" in t for t in texts) == 1, texts


def test_an_image_is_judged_live_as_its_recording_replays(tmp_path):
    """A camera that delivers images (the synthetic one): the pipeline gets the recorded JPEG decoded,
    exactly the image a replay of the run directory decodes, not the raw image."""
    failures: list[str] = []
    r = recorder(tmp_path, failures)
    run = r.start()
    assert run is not None
    raw = list(frames(5))
    live = [r.as_recorded(f) for f in raw]
    for f in live:
        r.frame(f, None)
    r.close()
    src = VideoFileSource(run / "video-0000.avi")
    replayed = list(src.frames())
    src.close()
    assert all(np.array_equal(a.image, b.image) for a, b in zip(live, replayed, strict=True))
    assert not np.array_equal(raw[0].image, live[0].image)  # JPEG is not the raw image
    # a camera's own JPEG is left as it came; nothing recorded: the raw image
    assert r.as_recorded(live[0]) is live[0]
    assert recorder(tmp_path / "off", failures, video=False).as_recorded(raw[0]) is raw[0]


def test_a_run_replays_decoded_as_the_daemon_decoded_it(tmp_path):
    """A camera's own MJPG is recorded whole and replayed grey at half size, VO's working width; a
    camera that delivered grey frames at half size (GStreamer, picamera2) is recorded at that size."""
    from vospoof_companion.replay.run_dir import RecordedVideo, load_run

    rng = np.random.default_rng(1)
    runs = {}
    for kind in ("mjpg", "grey"):
        r = recorder(tmp_path / kind, [])
        assert r.start() is not None
        for i in range(5):
            full = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
            if kind == "mjpg":
                _, buf = cv2.imencode(".jpg", full)
                f = Frame(i, 1.8e9 + i * 0.1, full, buf.tobytes())
            else:
                f = Frame(i, 1.8e9 + i * 0.1, full[::2, ::2, 0].copy(), reduce=2)
            r.frame(f, None)
        r.close()
        runs[kind] = run_dirs(tmp_path / kind)[0]
    for kind, path in runs.items():
        src = RecordedVideo(load_run(path), 64, 48, work_width=32)
        got = list(src.frames())
        src.close()
        assert len(got) == 5 and all(f.reduce == 2 for f in got), kind
        assert got[0].image.shape[:2] == (24, 32), kind
    assert got[0].image.ndim == 3  # the grey JPEG as any recorded JPEG: VO takes its grey


@pytest.mark.realtime
def test_the_writer_takes_what_is_queued_in_batches_not_a_wake_up_an_item():
    """At 200 items a second (a 30 fps camera's frames and the telemetry, recorded), the writer's loop
    comes round about once a nap, taking everything queued, in order, none lost."""
    import queue
    import threading
    import time

    q: queue.Queue = queue.Queue(2000)

    def produce():
        for i in range(60):
            q.put(("msg", i))
            time.sleep(0.005)
        q.put(("stop", None))

    threading.Thread(target=produce).start()
    got: list[tuple[str, int | None]] = []
    calls = 0
    while not got or got[-1][0] != "stop":
        got += take_queued(q, 0.1)
        calls += 1
    assert [i for k, i in got[:-1]] == list(range(60))
    assert calls <= 12  # one an item (61) before
