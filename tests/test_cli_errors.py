"""Bad input on the command line: a clear line and a non-zero exit, never a traceback; a daemon stopped
by SIGTERM stops cleanly."""

import os
import signal
import subprocess
import sys
import time

import pytest

from daemon_harness import daemon_process, started


def cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "vospoof_companion", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="module")
def flight(short_clean):
    return short_clean


def replay_args(flight, *extra: str) -> list[str]:
    return [
        "replay",
        str(flight.tlog),
        "--video",
        str(flight.video),
        "--config",
        str(flight.out_dir / "replay.yaml"),
        *extra,
    ]


def assert_clean_error(r: subprocess.CompletedProcess, code: int, needle: str) -> None:
    assert r.returncode == code, r.stderr
    assert "Traceback" not in r.stderr and needle in r.stderr, r.stderr


@pytest.mark.realtime
def test_a_binary_config_file(tmp_path, flight):
    bad = tmp_path / "config.yaml"
    bad.write_bytes(os.urandom(200) + b"\xa1\xff")
    r = cli(
        "replay",
        str(flight.tlog),
        "--video",
        str(flight.video),
        "--config",
        str(bad),
        "--out",
        str(tmp_path / "o"),
    )
    assert_clean_error(r, 2, "not a text (YAML) file")


def test_replay_out_naming_a_file(tmp_path, flight):
    f = tmp_path / "afile"
    f.write_text("")
    assert_clean_error(cli(*replay_args(flight, "--out", str(f))), 2, "exists and is not a directory")


def test_calibrate_out_in_a_missing_directory_fails_before_calibrating(tmp_path, flight):
    out = tmp_path / "nodir" / "airframe.yaml"
    r = cli(
        "calibrate",
        str(flight.tlog),
        "--video",
        str(flight.video),
        "--config",
        str(flight.out_dir / "replay.yaml"),
        "--out",
        str(out),
    )
    assert_clean_error(r, 2, "does not exist")
    assert "replay" not in r.stdout  # nothing was replayed first


def test_a_bad_value_given_on_the_command_line_is_named_as_the_command_lines(tmp_path, flight):
    """Not "defaults:" nor the config file: the file holds no such value."""
    r = cli(*replay_args(flight, "--set", "detector.window=-3", "--out", str(tmp_path / "o")))
    config = flight.out_dir / "replay.yaml"
    assert_clean_error(r, 2, f"{config}, with detector.window from the command line: detector.window: got -3")


def test_the_daemons_config_error_names_the_command_lines_keys_not_their_values(tmp_path):
    """A passphrase given on the command line beside a bad value stays out of the error (and the log)."""
    r = cli(
        "--set",
        "mavlink.signing_passphrase=hunter2-secret",
        "--set",
        "mavlink.component_id=255",
        "--set",
        "record.enabled=false",
        timeout=30,
    )
    keys = "mavlink.signing_passphrase, mavlink.component_id, record.enabled"
    assert_clean_error(r, 2, f"defaults, with {keys} from the command line")
    assert "hunter2-secret" not in r.stderr + r.stdout


def test_simulate_out_unwritable():
    assert_clean_error(
        cli("simulate", "clean", "--out", "/proc/vospoof-test"), 2, "cannot make this directory"
    )


def test_connect_to_a_bogus_device():
    r = cli(
        "--connect",
        "bogus:thing",
        "--set",
        "camera.source=synthetic",
        "--set",
        "record.enabled=false",
        timeout=30,
    )
    assert r.returncode != 0 and "Traceback" not in r.stderr and "bogus:thing" in r.stderr


@pytest.mark.realtime
def test_a_truncated_tlog_judges_nothing_and_says_so(tmp_path, flight):
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(flight.tlog.read_bytes()[:8000])  # telemetry ends seconds into the video
    r = cli(
        "replay",
        str(cut),
        "--video",
        str(flight.video),
        "--config",
        str(flight.out_dir / "replay.yaml"),
        "--out",
        str(tmp_path / "o"),
        "--no-plots",
    )
    assert r.returncode == 1 and "nothing was judged: 0 of" in r.stdout and "VERDICT" not in r.stdout


@pytest.mark.realtime
def test_sigterm_stops_the_daemon_cleanly(tmp_path, flight):
    """Under systemd the daemon is stopped by SIGTERM: it closes its recording and exits 0, quietly."""
    p = daemon_process(flight, tmp_path / "runs", stderr=subprocess.PIPE, text=True)
    try:
        run = started(p)
        time.sleep(1.0)  # a second of running: HEARTBEATs sent and recorded
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=20)
    finally:
        p.kill()
    err = run.err
    assert p.returncode == 0, err
    assert "Traceback" not in err and "closed file" not in err, err
    runs = list((tmp_path / "runs").glob("run-*"))
    assert len(runs) == 1 and (runs[0] / "flight.tlog").is_file() and (runs[0] / "run.json").is_file()
