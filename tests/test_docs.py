"""The docs tell the truth about the repository: no internal tracker references, no files or sections that
do not exist, generated tables that match the code, and the ground-station names the daemon sends.

Reads files and the argparse parser only (no subprocess), so it runs in well under a second.
"""

from __future__ import annotations

import argparse
import difflib
import re
from pathlib import Path

import pytest
from vospoof_companion.cli import build_parser
from vospoof_companion.daemon.ground_station import COURSE_OFFSET, NAMED_VALUES
from vospoof_companion.detection.types import StateChange, WindowResult
from vospoof_companion.outputs.files import (
    EVENT_COMMON_FIELDS,
    EVENT_FIELDS,
    WINDOW_COLUMNS,
    event_json,
    render_doc,
    window_row,
)
from vospoof_companion.pipeline.events import (
    EVENT_TYPES,
    CameraMirrored,
    ClockAligned,
    Event,
    GpsLost,
    GpsRecovered,
    HeadingFault,
    InputSkipped,
    LatencyEstimated,
    Payload,
    ReceiverSpoofing,
    ReferencesLearned,
    ReferencesNotLearned,
    SpoofingCleared,
    SpoofingDeclared,
    TurnCheck,
    VoDegraded,
    VoRecovered,
)

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "vospoof_companion"
REGENERATE = "python -m vospoof_companion.outputs.files --doc docs/replay.md"

DOCS = sorted(
    [
        ROOT / "README.md",
        ROOT / "sitl" / "README.md",
        PACKAGE / "config" / "default.yaml",
        *(ROOT / "docs").glob("*.md"),
        *(ROOT / "configs").glob("*.yaml"),
        *(p for p in (PACKAGE / "install").iterdir() if p.suffix in (".service", ".conf")),
    ]
)

# "issue 6", "issue #13", "issues 4 and 5", "PR #7": tracker references mean nothing to a user
TRACKER = re.compile(r"\b(?:issues?|pr|pull request)\s*#?\d+", re.IGNORECASE)
# a relative path with at least one slash; not part of a longer path, a URL or an absolute path
PATH = re.compile(r"(?<![\w./~:*<>-])(?:[\w.-]+/)+[\w.-]*")
BARE_PY = re.compile(r"(?<![\w./-])[\w-]+\.py\b")
# `FILE.md ("Heading")`, `FILE.md, "Heading"` and `"Heading" in FILE.md`
SECTION_AFTER = re.compile(r"([\w./-]+\.md)`?\)?,?\s*\(?\"([^\"\n]+)\"")
SECTION_BEFORE = re.compile(r"\"([^\"\n]+)\"\s+in\s+`?([\w./-]+\.md)")
# the repository as docs/daemon.md installs it (the venv is made there, not shipped)
INSTALLED = re.compile(r"/opt/vospoof-companion/((?!\.venv/)[\w./-]+)")
ROOT_DIRS = {"docs", "configs", "benchmarks", "vospoof_companion", "sitl", "systemd", "tests", ".ci"}
PACKAGE_DIRS = {p.name for p in PACKAGE.iterdir() if p.is_dir() and not p.name.startswith("__")}
DATA_SUFFIXES = {".tlog", ".avi", ".csv", ".png", ".jsonl", ".json"}  # flights in ../shared, outputs
EXTERNAL_PY = {"sim_vehicle.py", "mavproxy.py"}  # ArduPilot's tools, named in sitl/README.md
PY_NAMES = {p.name for d in (PACKAGE, ROOT / "tests", ROOT / "benchmarks") for p in d.rglob("*.py")}


def help_texts() -> list[str]:
    """Every description and help string of the command line, from the parser itself."""
    texts: list[str] = []

    def walk(p: argparse.ArgumentParser) -> None:
        texts.extend(t for t in (p.description, p.epilog) if t)
        for a in p._actions:
            if a.help:
                texts.append(str(a.help))
            if isinstance(a, argparse._SubParsersAction):
                texts.extend(str(c.help) for c in a._choices_actions if c.help)
                for sub in a.choices.values():
                    walk(sub)

    walk(build_parser())
    return texts


def sources() -> list[tuple[str, str]]:
    """(where, text) for every doc file and, as one, the command line's help."""
    return [(str(p.relative_to(ROOT)), p.read_text()) for p in DOCS] + [("cli help", "\n".join(help_texts()))]


def referenced_paths(text: str) -> list[str]:
    """Repository paths mentioned in `text` that must exist (relative to the root, or to the package
    for `sim/ground.py`-style mentions); data files and paths outside the repository are left alone."""
    out = []
    for m in PATH.finditer(text):
        path = m.group(0).rstrip(".,")
        first = path.split("/", 1)[0]
        if first in ROOT_DIRS | PACKAGE_DIRS and Path(path).suffix not in DATA_SUFFIXES:
            out.append(path)
    return out + [m.group(1).rstrip(".,") for m in INSTALLED.finditer(text)]


def exists(path: str) -> bool:
    first = path.split("/", 1)[0]
    return (ROOT / path).exists() or (first in PACKAGE_DIRS and (PACKAGE / path).exists())


def headings(md: Path) -> set[str]:
    return {
        line.lstrip("#").strip().replace("`", "").lower()
        for line in md.read_text().splitlines()
        if line.startswith("#")
    }


def test_doc_files_are_found() -> None:
    names = {str(p.relative_to(ROOT)) for p in DOCS}
    assert {
        "README.md",
        "docs/replay.md",
        "sitl/README.md",
        "vospoof_companion/install/vospoof-companion.service",
    } <= names
    assert len(help_texts()) > 30


@pytest.mark.parametrize("where,text", sources(), ids=lambda x: x if len(x) < 60 else "")
def test_no_tracker_references(where: str, text: str) -> None:
    found = sorted({m.group(0) for m in TRACKER.finditer(text)})
    assert not found, f"{where} refers to the tracker ({', '.join(found)}): say what it means instead"


@pytest.mark.parametrize("where,text", sources(), ids=lambda x: x if len(x) < 60 else "")
def test_referenced_files_exist(where: str, text: str) -> None:
    missing = sorted({p for p in referenced_paths(text) if not exists(p)})
    missing += sorted({m.group(0) for m in BARE_PY.finditer(text)} - PY_NAMES - EXTERNAL_PY)
    assert not missing, f"{where} mentions files that do not exist: {', '.join(missing)}"


@pytest.mark.parametrize("where,text", sources(), ids=lambda x: x if len(x) < 60 else "")
def test_referenced_sections_exist(where: str, text: str) -> None:
    refs = [m.groups() for m in SECTION_AFTER.finditer(text)]
    refs += [(f, h) for h, f in SECTION_BEFORE.findall(text)]
    missing = [
        f'{f} ("{h}")'
        for f, h in refs
        if not (ROOT / f).is_file() or h.replace("`", "").lower() not in headings(ROOT / f)
    ]
    assert not missing, f"{where} points to sections that do not exist: {', '.join(missing)}"


def test_the_checks_catch_what_they_are_for() -> None:
    bad = 'See docs/simulate.md, `sim/nowhere.py` and README.md ("Install as a service") (issue 6).'
    assert [p for p in referenced_paths(bad) if not exists(p)] == ["docs/simulate.md", "sim/nowhere.py"]
    assert TRACKER.search(bad) and TRACKER.search("issue #13") and not TRACKER.search("the issue's")
    assert SECTION_AFTER.findall(bad) == [("README.md", "Install as a service")]
    assert "install as a service" not in headings(ROOT / "README.md")
    # left alone: data, absolute paths, paths outside the repository; the installed copy is the repository
    assert referenced_paths("sitl/x.tlog /etc/vospoof-companion/x.yaml ../shared/paper/NOTES.md") == []
    assert referenced_paths("file:///opt/vospoof-companion/docs/x.md /opt/vospoof-companion/.venv/bin") == [
        "docs/x.md"
    ]
    assert SECTION_BEFORE.findall('see "Time" in\n`docs/beyond.md`') == [("Time", "docs/beyond.md")]


def test_replay_doc_tables_are_generated_from_the_code() -> None:
    doc = ROOT / "docs" / "replay.md"
    text = doc.read_text()
    expected = render_doc(text)
    diff = "".join(
        difflib.unified_diff(
            text.splitlines(True), expected.splitlines(True), "docs/replay.md", "generated", n=0
        )
    )
    assert text == expected, f"docs/replay.md's tables differ from the code; regenerate: {REGENERATE}\n{diff}"


def test_every_window_column_is_written() -> None:
    w = WindowResult(0, 1.0, 0.0, 2.0, None, None, judged=False, reason="no_vo")
    assert len(window_row(w)) == len(WINDOW_COLUMNS) == len(set(WINDOW_COLUMNS))


def _change(kind: str) -> StateChange:
    return StateChange(kind, 1.0, 1.0, 2.0, 3, 0.5, 1.0, 2.0, 2, 5, 9, ("sedcp",), {"sedcp": (0.5, 0.31)})


SAMPLES: list[Payload] = [
    SpoofingDeclared(_change("spoofing_declared"), {"sedcp": 0.5}),
    SpoofingCleared(_change("spoofing_cleared")),
    VoDegraded("dark"),
    VoRecovered("dark"),
    GpsLost("no 3D fix for 2.1 s"),
    GpsRecovered(3),
    HeadingFault(30.0, 30.5, 0.5),
    LatencyEstimated(0.2, 0.1, True, 0.02, 0.3, 0.9, 20),
    ClockAligned(-1.24, "estimated", True, 240.0, 0.3),
    ReferencesLearned({"course_offset_deg": 1.0, "speed_log_scale": 0.01}),
    ReferencesNotLearned({"course_offset_deg": "too few straight windows", "speed_log_scale": "no height"}),
    ReceiverSpoofing(0, 3, 1),
    TurnCheck(False, 0.13, 0.003, 0.13, 0.03, "time offset known to 133 ms, 30 ms needed"),
    CameraMirrored(40.0, 42.0),
    InputSkipped("video-0002.avi", "skipped: OpenCV cannot open this video"),
]


def test_every_event_type_is_documented() -> None:
    assert [p.kind for p in SAMPLES] == list(EVENT_TYPES) == list(EVENT_FIELDS)


@pytest.mark.parametrize("payload", SAMPLES, ids=lambda p: p.kind)
def test_documented_event_keys_are_the_keys_written(payload: Payload) -> None:
    keys = list(event_json(Event(5.0, 1.0, 2.0, payload)))
    documented = [k for k, _ in EVENT_COMMON_FIELDS] + [k for k, _ in EVENT_FIELDS[payload.kind][1]]
    assert keys == documented


def test_daemon_doc_names_every_named_value_float() -> None:
    doc = (ROOT / "docs" / "daemon.md").read_text()
    missing = [n for n in (*(name for name, _ in NAMED_VALUES), COURSE_OFFSET) if f"`{n}`" not in doc]
    assert not missing, f"docs/daemon.md does not name the NAMED_VALUE_FLOATs {missing}"
