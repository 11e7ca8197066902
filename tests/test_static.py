"""ruff and mypy, as configured in pyproject.toml, are part of the test suite."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run(*cmd):
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_ruff():
    if shutil.which("ruff") is None and run(sys.executable, "-m", "ruff", "--version").returncode:
        pytest.fail("ruff is not installed: install the dev extra (pip install -e '.[dev]')")
    r = run(sys.executable, "-m", "ruff", "check", ".")
    assert r.returncode == 0, r.stdout + r.stderr


def test_mypy():
    r = run(sys.executable, "-m", "mypy")
    assert r.returncode == 0, r.stdout + r.stderr


def test_ci_runs_exactly_the_readmes_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    marker = "# the README's test command:"
    line = ci.split(marker, 1)[1].strip().splitlines()[0]
    assert line in readme, f"{line!r} is not in README.md"
