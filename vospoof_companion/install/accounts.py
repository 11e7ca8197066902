"""Users and groups as the files under an install root say (`/etc/passwd`, `/etc/group`).

Read from the files rather than through NSS so that `--root DIR` (an SD-card image, a test's
directory) is read the same way as `/`; the system users and groups install deals with live there.
"""

from __future__ import annotations

from pathlib import Path

# The groups that own cameras and serial ports: Debian, Raspberry Pi OS, Ubuntu and Jetson Linux use
# video and dialout; Arch and Fedora's serial group is uucp (or dialout).
CAMERA_GROUPS = ("video",)
SERIAL_GROUPS = ("dialout", "uucp")


def _rows(path: Path) -> list[list[str]]:
    if not path.is_file():
        return []
    return [line.split(":") for line in path.read_text().splitlines() if line and not line.startswith("#")]


def lookup_user(root: Path, name: str) -> tuple[int, int] | None:
    """(uid, gid) of `name` in ROOT/etc/passwd, or None when it is not there."""
    for row in _rows(root / "etc" / "passwd"):
        if len(row) >= 4 and row[0] == name:
            return int(row[2]), int(row[3])
    return None


def lookup_group(root: Path, name: str) -> int | None:
    """The gid of group `name` in ROOT/etc/group, or None when it is not there."""
    for row in _rows(root / "etc" / "group"):
        if len(row) >= 3 and row[0] == name:
            return int(row[2])
    return None


def groups(root: Path) -> dict[str, set[str]]:
    """Every group in ROOT/etc/group with its listed members."""
    return {
        row[0]: {m for m in row[3].split(",") if m} for row in _rows(root / "etc" / "group") if len(row) >= 4
    }


def device_groups(root: Path) -> tuple[list[str], list[str]]:
    """(the camera and serial groups present under `root`, the kinds missing, e.g. ["serial"])."""
    present = groups(root)
    found, missing = [], []
    for kind, names in (("camera", CAMERA_GROUPS), ("serial", SERIAL_GROUPS)):
        name = next((n for n in names if n in present), None)
        if name is None:
            missing.append(f"{kind} ({' or '.join(names)})")
        else:
            found.append(name)
    return found, missing
