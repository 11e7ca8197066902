"""`vospoof-companion install` / `uninstall` under a directory standing in for a companion's `/`."""

import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from vospoof_companion.cli import main
from vospoof_companion.install.accounts import groups, lookup_user
from vospoof_companion.install.installer import render_unit
from vospoof_companion.install.steps import InstallError

IS_ROOT = os.geteuid() == 0
UNIT = Path("etc/systemd/system/vospoof-companion.service")
DROPIN = Path("etc/systemd/system/vospoof-companion.service.d/jetson-argus.conf")
CONFIG = Path("etc/vospoof-companion/config.yaml")
STATE = Path("var/lib/vospoof-companion")
WANTS = Path("etc/systemd/system/multi-user.target.wants/vospoof-companion.service")


@pytest.fixture
def root(tmp_path):
    """A minimal Debian-like root: passwd, group with video and dialout, nologin."""
    r = tmp_path / "root"
    (r / "etc").mkdir(parents=True)
    (r / "usr/sbin").mkdir(parents=True)
    (r / "usr/sbin/nologin").touch()
    (r / "etc/passwd").write_text("root:x:0:0:root:/root:/bin/bash\n")
    (r / "etc/group").write_text("root:x:0:\nvideo:x:44:\ndialout:x:20:\n")
    return r


def install(root, *args):
    return main(["install", "--root", str(root), *args])


def tree(root):
    """Every path under root with its mode, owner and content: what a dry run must not change."""
    out = {}
    for p in sorted(root.rglob("*")):
        st = p.lstat()
        out[str(p.relative_to(root))] = (
            st.st_mode,
            st.st_uid,
            st.st_gid,
            p.read_bytes() if p.is_file() else None,
        )
    return out


def assert_verifies(unit):
    r = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "vospoof-companion.service" not in r.stderr, r.stderr  # no warning about our unit


def mode(p):
    return stat.S_IMODE(p.stat().st_mode)


def test_install_writes_the_unit_config_state_dir_and_user(root, capsys):
    assert install(root) == 0
    unit = (root / UNIT).read_text()
    script = Path(sys.executable).parent / "vospoof-companion"
    assert f"ExecStart={script} run --config /etc/vospoof-companion/config.yaml\n" in unit
    assert "User=vospoof\nGroup=vospoof\nSupplementaryGroups=video dialout\n" in unit
    assert "ProtectSystem=strict" in unit  # the template's hardening is kept
    assert "Type=notify" in unit and "WatchdogSec=" in unit and "Restart=on-failure" in unit
    assert mode(root / UNIT) == 0o644
    assert mode(root / CONFIG) == 0o640 and "connect: /dev/ttyAMA0,921600" in (root / CONFIG).read_text()
    assert mode(root / STATE) == 0o750
    assert not (root / DROPIN).exists()  # not a Jetson
    if IS_ROOT:
        ids = lookup_user(root, "vospoof")
        assert ids is not None
        uid, gid = ids
        assert (root / STATE).stat().st_uid == uid and (root / STATE).stat().st_gid == gid
        assert (root / UNIT).stat().st_uid == 0 and (root / CONFIG).stat().st_uid == 0
        assert (root / CONFIG).stat().st_gid == gid  # the service reads it through its group
        assert {"video", "dialout"} == {g for g, members in groups(root).items() if "vospoof" in members}
        assert "/usr/sbin/nologin" in (root / "etc/passwd").read_text()
    if shutil.which("systemctl"):
        # no systemd running under --root: enabled for the image's next boot, not started
        assert (root / WANTS).is_symlink()
    out = capsys.readouterr().out
    assert "daemon-reload" not in out and "--now" not in out


def test_install_is_idempotent(root, capsys):
    assert install(root) == 0
    before = tree(root)
    capsys.readouterr()
    assert install(root) == 0
    out = capsys.readouterr().out
    assert tree(root) == before
    assert "write" not in out and "make" not in out and "useradd" not in out
    assert out.count("unchanged") == 4  # config dir, config, state dir, unit


def test_dry_run_prints_every_file_and_command_and_changes_nothing(root, capsys):
    before = tree(root)
    assert install(root, "--dry-run") == 0
    out = capsys.readouterr().out
    assert tree(root) == before
    for path in (UNIT, CONFIG, STATE):
        assert f"{root / path}" in out
    assert "    ExecStart=" in out  # the unit's text
    if IS_ROOT:
        assert "would run useradd --root" in out
    if shutil.which("systemctl"):
        assert f"would run systemctl --root={root} enable vospoof-companion.service" in out


def test_no_start_enables_nothing(root, capsys):
    assert install(root, "--no-start") == 0
    assert (root / UNIT).is_file() and not (root / WANTS).exists()
    assert "not enabled (--no-start)" in capsys.readouterr().out


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_the_installed_unit_passes_systemd_analyze_verify(root):
    (root / "etc/nv_tegra_release").touch()
    assert install(root, "--no-start") == 0
    # the drop-in joined to the unit, as systemd merges them
    merged = root / "merged" / "vospoof-companion.service"
    merged.parent.mkdir()
    merged.write_text((root / UNIT).read_text() + (root / DROPIN).read_text())
    for unit in (root / UNIT, merged):
        assert_verifies(unit)


def test_jetson_gets_the_argus_drop_in(root):
    (root / "etc/nv_tegra_release").write_text("# R36 (release), REVISION: 3.0\n")
    assert install(root, "--no-start") == 0
    assert (root / DROPIN).read_text().startswith("# Jetson drop-in")
    assert mode(root / DROPIN) == 0o644


def test_an_operators_config_is_kept_and_the_new_one_goes_beside_it(root, tmp_path, capsys):
    mine = "mavlink:\n  connect: udpin:127.0.0.1:14560\n"
    (root / CONFIG).parent.mkdir(parents=True)
    (root / CONFIG).write_text(mine)
    assert install(root, "--no-start") == 0
    assert (root / CONFIG).read_text() == mine  # no --config: kept, nothing beside it
    assert not (root / "etc/vospoof-companion/config.yaml.new").exists()
    given = tmp_path / "sitl.yaml"
    given.write_text("camera:\n  source: synthetic\n")
    assert install(root, "--no-start", "--config", str(given)) == 0
    assert (root / CONFIG).read_text() == mine
    assert (root / "etc/vospoof-companion/config.yaml.new").read_text() == given.read_text()
    assert "config.yaml.new beside it" in capsys.readouterr().out


def test_the_config_is_never_readable_by_others_and_a_tighter_mode_is_kept(root, tmp_path, capsys):
    """The config may hold the signing passphrase (as ssh treats its keys)."""
    given = tmp_path / "signed.yaml"
    given.write_text("mavlink:\n  signing_passphrase: hunter2\n")
    assert install(root, "--no-start", "--config", str(given)) == 0
    assert mode(root / CONFIG) == 0o640
    os.chmod(root / CONFIG, 0o600)  # the operator's choice
    assert install(root, "--no-start", "--config", str(given)) == 0
    assert mode(root / CONFIG) == 0o600
    given.write_text("mavlink:\n  signing_passphrase: hunter3\n")
    assert install(root, "--no-start", "--config", str(given)) == 0
    assert mode(root / "etc/vospoof-companion/config.yaml.new") == 0o640
    assert "kept the tighter mode 0600" in capsys.readouterr().out


def test_a_bad_config_stops_the_install_before_anything_is_written(root, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("camera:\n  sauce: v4l2:/dev/video0\n")
    before = tree(root)
    assert install(root, "--config", str(bad)) == 2
    assert tree(root) == before


def test_missing_device_groups_are_said_and_left_out_of_the_unit(root, capsys):
    (root / "etc/group").write_text("root:x:0:\nvideo:x:44:\n")
    assert install(root, "--no-start") == 0
    assert "SupplementaryGroups=video\n" in (root / UNIT).read_text()
    assert "no serial (dialout or uucp) group" in capsys.readouterr().out


def test_uninstall_removes_what_install_made_and_keeps_the_recordings(root, capsys):
    (root / "etc/nv_tegra_release").touch()
    assert install(root) == 0
    recording = root / STATE / "vospoof-20261215-120000.tlog"
    recording.write_bytes(b"\xfd\x09")
    before = tree(root)
    assert main(["uninstall", "--root", str(root), "--dry-run"]) == 0
    assert tree(root) == before
    assert main(["uninstall", "--root", str(root)]) == 0
    for gone in (UNIT, DROPIN, DROPIN.parent, WANTS):
        assert not (root / gone).exists() and not (root / gone).is_symlink()
    assert recording.read_bytes() == b"\xfd\x09"
    assert (root / CONFIG).is_file()  # kept without --purge
    assert main(["uninstall", "--root", str(root), "--purge"]) == 0
    assert not (root / CONFIG).parent.exists()
    assert lookup_user(root, "vospoof") is None
    assert recording.read_bytes() == b"\xfd\x09"
    assert "kept the recordings" in capsys.readouterr().out


def test_the_template_must_hold_every_key_install_sets():
    with pytest.raises(InstallError, match="ExecStart"):
        render_unit("[Service]\nUser=x\n", {"ExecStart": "/bin/true", "User": "y"})
    assert render_unit("[Service]\nUser=x\n#User=z\n", {"User": "y"}) == "[Service]\nUser=y\n#User=z\n"


def test_an_interpreter_in_a_home_directory_gets_protecthome_read_only():
    from vospoof_companion.install.installer import InstallOptions, unit_text

    unit, notes = unit_text(InstallOptions(program=("/home/pi/.local/bin/vospoof-companion",)), ["video"])
    assert "ProtectHome=read-only\n" in unit and "ProtectHome=yes" not in unit
    assert "ExecStart=/home/pi/.local/bin/vospoof-companion run --config" in unit
    assert "home directory" in notes[0]
    unit, notes = unit_text(InstallOptions(program=("/opt/v c/bin/python", "-m", "vospoof_companion")), [])
    assert 'ExecStart="/opt/v c/bin/python" -m vospoof_companion run' in unit and not notes


def test_preflight_only_when_asked_and_removed_when_no_longer_asked(root):
    preflight = root / "etc/systemd/system/vospoof-companion.service.d/preflight.conf"
    assert install(root, "--no-start") == 0
    assert not preflight.exists()
    assert install(root, "--no-start", "--preflight") == 0
    text = preflight.read_text()
    script = Path(sys.executable).parent / "vospoof-companion"
    assert f"ExecStartPre={script} check --seconds 10 --config /etc/vospoof-companion/config.yaml\n" in text
    if shutil.which("systemd-analyze"):
        merged = root / "merged" / "vospoof-companion.service"
        merged.parent.mkdir()
        merged.write_text((root / UNIT).read_text() + text)
        assert_verifies(merged)
    assert install(root, "--no-start") == 0
    assert not preflight.exists()


def test_the_unit_allows_only_the_configured_mavlink_peers():
    from vospoof_companion.install.installer import ip_policy

    assert ip_policy("/dev/ttyAMA0,921600")[:2] == ("any", "localhost")
    assert ip_policy("udp:127.0.0.1:14550")[:2] == ("any", "localhost")
    assert ip_policy("tcp:192.168.144.10:5760")[:2] == ("any", "localhost 192.168.144.10")
    deny, allow, note = ip_policy("udp:0.0.0.0:14550")  # the default: every host that reaches the port
    assert (deny, allow) == ("", "") and "listens on every interface" in note


def test_a_loopback_endpoint_gets_a_loopback_only_unit(root, tmp_path):
    cfg = tmp_path / "config.yaml"
    cfg.write_text("mavlink:\n  connect: udp:127.0.0.1:14550\n")
    from vospoof_companion.install.installer import InstallOptions, unit_text

    unit, notes = unit_text(InstallOptions(root=root, config=cfg), ["video"])
    assert "IPAddressDeny=any\n" in unit and "IPAddressAllow=localhost\n" in unit and notes == []
    assert "SystemCallFilter=@system-service" in unit


@pytest.mark.skipif(not IS_ROOT, reason="useradd --root needs root")
def test_uninstall_purge_removes_only_a_user_install_created(root, capsys):
    (root / "etc/passwd").write_text(
        "root:x:0:0:root:/root:/bin/bash\npilot:x:1000:1000::/home/pilot:/bin/bash\n"
    )
    (root / "etc/group").write_text((root / "etc/group").read_text() + "pilot:x:1000:\n")
    assert install(root, "--no-start", "--user", "pilot") == 0  # an existing login user as the service's
    assert main(["uninstall", "--root", str(root), "--purge", "--user", "pilot"]) == 0
    assert lookup_user(root, "pilot") == (1000, 1000)
    assert "kept user pilot: it was there before install" in capsys.readouterr().out
    assert install(root, "--no-start") == 0  # vospoof, created by install: removed by --purge
    assert main(["uninstall", "--root", str(root), "--purge"]) == 0
    assert lookup_user(root, "vospoof") is None and not (root / CONFIG).parent.exists()


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_a_percent_and_a_dollar_in_the_interpreters_path_reach_systemd_as_they_are(tmp_path):
    """systemd expands `%h` and `$VAR` in ExecStart: the unit must name the interpreter that exists."""
    from vospoof_companion.install.installer import InstallOptions, unit_text

    script = tmp_path / "venv 50%h $HOME" / "bin" / "vospoof-companion"
    script.parent.mkdir(parents=True)
    script.write_text("#!/bin/sh\n")
    script.chmod(0o755)
    unit, _ = unit_text(InstallOptions(program=(str(script), "--set", "x=$HOME 5%")), [])
    assert '"--set" "x=$$HOME 5%%"' not in unit and '"x=$$HOME 5%%"' in unit
    path = tmp_path / "vospoof-companion.service"
    path.write_text(unit)
    assert_verifies(path)  # systemd finds the executable: %% and the literal $ were read back right
    path.write_text(unit.replace("%%h", "%h"))
    r = subprocess.run(["systemd-analyze", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert "is not executable" in r.stderr  # what the unescaped unit did: %h became a home directory


def test_an_interpreter_path_systemd_refuses_is_said_before_anything_is_written(root):
    from vospoof_companion.install.installer import InstallOptions, install_steps

    with pytest.raises(InstallError, match="quote or a backslash"):
        install_steps(InstallOptions(root=root, program=('/opt/a"b/bin/vospoof-companion',)))


def test_a_missing_config_is_a_clear_error(root, tmp_path, caplog):
    before = tree(root)
    assert install(root, "--config", str(tmp_path / "missing.yaml")) == 2
    assert "missing.yaml: cannot read: No such file or directory" in caplog.text
    assert tree(root) == before
