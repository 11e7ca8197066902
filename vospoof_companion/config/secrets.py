"""A secret on disk (the signing key file, a config holding `mavlink.signing_passphrase`) is the
service's alone, as ssh holds a private key: with the key anyone can command the vehicle and feed the
detector signed telemetry.

- readable or writable by every user (mode & 0o007): refused, with the `chmod` that fixes it;
- readable by a group other than the process's own (mode & 0o070): a loud warning (`install` gives the
  config 0640 root:vospoof, the service's group, which is not warned about).

Checked where the daemon and `check` load them; the offline tools never read the key.
"""

from __future__ import annotations

import grp
import logging
import os
import stat
from pathlib import Path

import yaml

from vospoof_companion.config.loader import ConfigError

log = logging.getLogger(__name__)


def _group_name(gid: int) -> str:
    try:
        return grp.getgrgid(gid).gr_name
    except KeyError:
        return str(gid)


def check_secret_file(path: Path, what: str, source: str) -> None:
    """Refuse `path` when every user can read (or write) it; warn when another group can read it."""
    try:
        st = path.stat()
    except OSError:
        return  # reading it says what is wrong
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o007:
        raise ConfigError(
            f"{source}: {what} {path} is open to every user on this computer (mode {mode:04o}), and "
            f"anyone with the key can command the vehicle: chmod 600 {path} (or 640, group vospoof)"
        )
    if mode & 0o070 and st.st_gid != os.getegid():
        log.warning(
            "%s: %s %s is readable by group %s (mode %04o): everyone in it has the signing key; "
            "chmod 600 %s, or give it the service's group",
            source,
            what,
            path,
            _group_name(st.st_gid),
            mode,
            path,
        )


def holds_secret(path: Path) -> bool:
    """Whether the YAML config at `path` sets `mavlink.signing_passphrase` (read as the loader does;
    a file it cannot read holds nothing here: the loader's own error says why)."""
    try:
        loaded = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False
    m = loaded.get("mavlink") if isinstance(loaded, dict) else None
    return isinstance(m, dict) and bool(m.get("signing_passphrase"))


def check_config_secrets(path: Path | None, source: str) -> None:
    """The daemon's or `check`'s config file, when it holds the signing passphrase."""
    if path is not None and holds_secret(Path(path)):
        check_secret_file(Path(path), "the config, which holds mavlink.signing_passphrase,", source)
