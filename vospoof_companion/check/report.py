"""A check's outcome: one line each (ok / warn / fail with what to change, skip with why it was not
run), and the whole as JSON."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Literal

Status = Literal["ok", "warn", "fail", "skip"]


@dataclass(frozen=True)
class Line:
    check: str  # short name: camera.size, link.heartbeat, gps.fix, ...
    status: Status
    text: str  # what was found and, unless ok, what to change


@dataclass
class Report:
    lines: list[Line] = field(default_factory=list)

    def add(self, check: str, status: Status, text: str) -> None:
        self.lines.append(Line(check, status, text))

    @property
    def failed(self) -> bool:
        return any(ln.status == "fail" for ln in self.lines)

    def line(self, check: str) -> Line:
        return next(ln for ln in self.lines if ln.check == check)

    def text(self) -> str:
        width = max((len(ln.check) for ln in self.lines), default=0)
        return "\n".join(f"{ln.status.upper():4}  {ln.check:{width}}  {ln.text}" for ln in self.lines)

    def json(self) -> str:
        return json.dumps({"ok": not self.failed, "checks": [asdict(ln) for ln in self.lines]})
