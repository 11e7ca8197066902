"""What install and uninstall do, as steps that are printed (`--dry-run`) or applied.

Each step is idempotent on its own: a file already holding the wanted text, mode and owner, a
directory already there and a file already gone are left alone and reported as such, so running
install twice changes nothing the second time.
"""

from __future__ import annotations

import dataclasses
import os
import stat
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from vospoof_companion.install.accounts import lookup_group, lookup_user


class InstallError(RuntimeError):
    """A step that could not be done (a command failed, a path is in the way)."""


@dataclass(frozen=True)
class WriteFile:
    path: Path
    text: str
    mode: int
    owner: str  # a user name under the install root
    show: bool = True  # print the text in --dry-run (not for a copied config)
    group: str = ""  # a group under the install root ("" or absent there: the owner's own)
    never_loosen: bool = False  # an existing file keeps any permission bit `mode` would add


@dataclass(frozen=True)
class MakeDir:
    path: Path
    mode: int
    owner: str


@dataclass(frozen=True)
class Remove:
    """A file, or a directory when it is empty (one with anything left in it is kept and said so)."""

    path: Path


@dataclass(frozen=True)
class Run:
    argv: tuple[str, ...]
    check: bool = True  # False: a failure is reported and the next step still runs


@dataclass(frozen=True)
class Note:
    text: str


Step = WriteFile | MakeDir | Remove | Run | Note


def apply_steps(steps: Sequence[Step], root: Path, dry_run: bool, out: TextIO) -> None:
    """Print each step and, unless `dry_run`, do it; owners are set only when running as root."""
    removed: set[Path] = set()  # for --dry-run: a directory whose files are removed first is empty
    for step in steps:
        if isinstance(step, WriteFile):
            _write(step, root, dry_run, out)
        elif isinstance(step, MakeDir):
            _make_dir(step, root, dry_run, out)
        elif isinstance(step, Remove):
            _remove(step, dry_run, out, removed)
        elif isinstance(step, Run):
            _run(step, dry_run, out)
        else:
            print(f"note: {step.text}", file=out)


def _would(dry_run: bool, verb: str) -> str:
    return f"would {verb}" if dry_run else verb


def _write(step: WriteFile, root: Path, dry_run: bool, out: TextIO) -> None:
    if step.never_loosen and step.path.is_file():
        tighter = step.mode & stat.S_IMODE(step.path.stat().st_mode)
        if tighter != step.mode:
            step = dataclasses.replace(step, mode=tighter)
            print(f"note: kept the tighter mode {tighter:04o} of {step.path}", file=out)
    label = f"{step.path} ({step.mode:04o} {step.owner}{':' + step.group if step.group else ''})"
    if step.path.is_file() and step.path.read_text() == step.text and _attrs_ok(step.path, step, root):
        print(f"unchanged {label}", file=out)
        return
    print(f"{_would(dry_run, 'write')} {label}", file=out)
    if dry_run:
        if step.show:
            print("".join(f"    {line}\n" for line in step.text.splitlines()), end="", file=out)
        return
    step.path.parent.mkdir(parents=True, exist_ok=True)
    tmp = step.path.with_name(step.path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)  # never readable before its chmod
    with os.fdopen(fd, "w") as f:
        f.write(step.text)
    os.chmod(tmp, step.mode)
    _chown(tmp, step.owner, root, step.group)
    os.replace(tmp, step.path)


def _make_dir(step: MakeDir, root: Path, dry_run: bool, out: TextIO) -> None:
    label = f"{step.path}/ ({step.mode:04o} {step.owner})"
    if step.path.is_dir() and _attrs_ok(step.path, step, root):
        print(f"unchanged {label}", file=out)
        return
    print(f"{_would(dry_run, 'make')} {label}", file=out)
    if dry_run:
        return
    step.path.mkdir(parents=True, exist_ok=True)
    os.chmod(step.path, step.mode)
    _chown(step.path, step.owner, root)


def _remove(step: Remove, dry_run: bool, out: TextIO, removed: set[Path]) -> None:
    path = step.path
    if not path.exists() and not path.is_symlink():
        return
    if path.is_dir() and any(p not in removed for p in path.iterdir()):
        print(f"kept {path}/ (not empty)", file=out)
        return
    print(f"{_would(dry_run, 'remove')} {path}", file=out)
    removed.add(path)
    if not dry_run:
        path.rmdir() if path.is_dir() and not path.is_symlink() else path.unlink()


def _run(step: Run, dry_run: bool, out: TextIO) -> None:
    print(f"{_would(dry_run, 'run')} {' '.join(step.argv)}", file=out)
    if dry_run:
        return
    try:
        r = subprocess.run(step.argv, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise InstallError(f"{step.argv[0]}: {e}") from e
    if r.returncode != 0:
        msg = f"{' '.join(step.argv)} exited with {r.returncode}: {(r.stderr or r.stdout).strip()}"
        if step.check:
            raise InstallError(msg)
        print(f"  ({msg})", file=out)


def _owner_ids(owner: str, root: Path, group: str = "") -> tuple[int, int] | None:
    ids = lookup_user(root, owner) if os.geteuid() == 0 else None
    gid = lookup_group(root, group) if ids is not None and group else None
    return ids if ids is None or gid is None else (ids[0], gid)


def _attrs_ok(path: Path, step: WriteFile | MakeDir, root: Path) -> bool:
    st = path.stat()
    if st.st_mode & 0o7777 != step.mode:
        return False
    ids = _owner_ids(step.owner, root, step.group if isinstance(step, WriteFile) else "")
    return ids is None or (st.st_uid, st.st_gid) == ids


def _chown(path: Path, owner: str, root: Path, group: str = "") -> None:
    ids = _owner_ids(owner, root, group)
    if ids is not None:
        os.chown(path, *ids)
