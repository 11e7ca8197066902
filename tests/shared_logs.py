"""The public logs in `../shared/tlogs` (read in place; tests skip without them), and a cut of one."""

from __future__ import annotations

from pathlib import Path

import pytest
from vospoof_companion.mavlink.tlog import TlogWriter, read_tlog

SHARED = Path(__file__).resolve().parents[2] / "shared" / "tlogs"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/tlogs is not here")


def first_seconds(src: Path, seconds: float, dst: Path) -> Path:
    """The log's first `seconds` of reception time, each packet byte for byte: a test about the minutes
    around an event need not render and judge the rest of the flight."""
    with TlogWriter(dst, 255, 0) as w:
        start = None
        for t, msg in read_tlog(src):
            start = t if start is None else start
            if t - start > seconds:
                break
            w.write_raw(t, bytes(msg.get_msgbuf()))
    return dst
