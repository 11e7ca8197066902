"""Signing settings where they belong: `check` signs as the daemon does (an autopilot that requires
signing hears its stream requests), a secret on disk that others can read is refused, and the offline
tools (replay, calibrate, audit) never read the link's key, so a signed run replays off the drone."""

import logging
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from vospoof_companion.audit.discovery import FlightInputs
from vospoof_companion.audit.job import FlightJob, resolved_config
from vospoof_companion.check.session import _listen
from vospoof_companion.config import ConfigError, load_config
from vospoof_companion.config.build import settings
from vospoof_companion.config.secrets import check_config_secrets
from vospoof_companion.mavlink.signing import key_from_passphrase
from vospoof_companion.sim.autopilot import SimAutopilot

from daemon_harness import SPEED, free_port

PASSPHRASE = "vospoof test key"
SIGNED = {"mavlink.signing_passphrase": PASSPHRASE, "mavlink.require_signed": True}


@pytest.fixture(scope="module")
def flight(short_clean):
    return short_clean


@pytest.mark.realtime
def test_check_signs_so_an_autopilot_that_requires_signing_hears_its_stream_requests(flight, tmp_path):
    """Before, `check` opened the link unsigned: the autopilot refused its HEARTBEATs and every
    SET_MESSAGE_INTERVAL, and the streams were judged too slow."""
    port = free_port()
    s = settings(load_config(None, {"mavlink.connect": f"udpin:127.0.0.1:{port}", **SIGNED}), "test")
    ap = SimAutopilot(
        flight.tlog, f"udpout:127.0.0.1:{port}", speed=SPEED, signing_key=key_from_passphrase(PASSPHRASE)
    ).start()
    try:
        rec = _listen(s, tmp_path / "check.tlog", time.time() + 3.0, time.time)
    finally:
        ap.stop()
    assert rec.heartbeat is not None and rec.error == ""
    assert ap.seen.message_intervals, ap.seen.commands  # the autopilot took the requests
    assert ap.seen.heartbeats  # and the check's HEARTBEAT


def key_file(tmp_path: Path, mode: int) -> Path:
    p = tmp_path / "signing.key"
    p.write_bytes(bytes(range(32)))
    p.chmod(mode)
    return p


def link_settings(key: Path):
    return settings(load_config(None, {"mavlink.signing_key_file": str(key)}), "test")


def test_a_key_file_every_user_can_read_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"open to every user .*mode 0644.*chmod 600"):
        link_settings(key_file(tmp_path, 0o644))
    assert link_settings(key_file(tmp_path, 0o600)).mavlink.signing is not None


def test_a_key_file_of_the_services_own_group_is_taken_quietly(tmp_path, caplog):
    with caplog.at_level(logging.WARNING):
        assert link_settings(key_file(tmp_path, 0o640)).mavlink.signing is not None
    assert not caplog.records  # our own group: 640 root:vospoof is what install makes


def test_a_key_file_another_group_can_read_is_warned_about(tmp_path, caplog, monkeypatch):
    key = key_file(tmp_path, 0o640)
    monkeypatch.setattr("os.getegid", lambda: key.stat().st_gid + 1)  # the service runs in another group
    with caplog.at_level(logging.WARNING):
        assert link_settings(key).mavlink.signing is not None
    assert "is readable by group" in caplog.text and "signing key" in caplog.text


def test_a_config_holding_the_passphrase_must_not_be_open_to_all(tmp_path):
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"mavlink": {"signing_passphrase": PASSPHRASE}}))
    cfg.chmod(0o644)
    with pytest.raises(ConfigError, match=r"holds mavlink\.signing_passphrase"):
        check_config_secrets(cfg, str(cfg))
    cfg.chmod(0o600)
    check_config_secrets(cfg, str(cfg))
    plain = tmp_path / "plain.yaml"
    plain.write_text(yaml.safe_dump({"mavlink": {"connect": "udpin:0.0.0.0:14550"}}))
    plain.chmod(0o644)
    check_config_secrets(plain, str(plain))  # no secret in it: its mode is its owner's business


def test_the_daemon_refuses_a_config_with_an_open_secret(tmp_path):
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"mavlink": {"signing_passphrase": PASSPHRASE}}))
    cfg.chmod(0o604)
    r = subprocess.run(
        [sys.executable, "-m", "vospoof_companion", "--config", str(cfg), "--connect", "udpin:127.0.0.1:0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "open to every user" in r.stderr and "Traceback" not in r.stderr, r.stderr


OFFLINE_SIGNED = {"mavlink.signing_key_file": "/nonexistent/signing.key", "mavlink.require_signed": True}


def test_offline_settings_never_read_the_key(tmp_path):
    cfg = load_config(None, OFFLINE_SIGNED)
    with pytest.raises(ConfigError, match="signing_key_file"):
        settings(cfg, "run config.yaml")  # the link's: the key is needed
    assert settings(cfg, "run config.yaml", link=False).mavlink.signing is None


def test_audit_of_a_signed_flight_off_the_drone(flight, tmp_path):
    recorded = tmp_path / "config.yaml"
    recorded.write_text(
        yaml.safe_dump({"mavlink": {"signing_key_file": "/nonexistent/k", "require_signed": True}})
    )
    f = FlightInputs("f", flight.tlog, flight.video, None, recorded)
    cfg = resolved_config(FlightJob(f, tmp_path / "out"))
    assert cfg["mavlink"]["require_signed"] is True


@pytest.mark.realtime
def test_replay_of_a_signed_flight_off_the_drone(flight, tmp_path):
    """Before: exit 2, "'mavlink.signing_key_file' /nonexistent/signing.key: No such file or directory"."""
    cfg = tmp_path / "signed.yaml"
    base = yaml.safe_load((flight.out_dir / "replay.yaml").read_text()) or {}
    base.setdefault("mavlink", {}).update(
        {"signing_key_file": "/nonexistent/signing.key", "require_signed": True}
    )
    cfg.write_text(yaml.safe_dump(base))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "vospoof_companion",
            "replay",
            str(flight.tlog),
            "--video",
            str(flight.video),
            "--config",
            str(cfg),
            "--out",
            str(tmp_path / "out"),
            "--no-plots",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "signing_key_file" not in r.stderr
