"""Which flights a fleet holds: PATH arguments -> one `FlightInputs` per flight, in a stable order.

A flight is a tlog, the camera's video with its `<stem>.times.csv`, and the config it was flown with.
The layouts are recognised by `flight_in_dir` and `pairs_in_dir` (the one place to teach new ones):

- a run directory the daemon recorded (`run.json`, flight.tlog, video-NNNN.avi segments with their
  times, config.yaml), replayed as `replay RUN_DIR` replays it;
- a flight directory: exactly one `*.tlog` and one video, of different stems (what `vospoof-companion
  simulate` writes: flight.tlog, camera.avi + camera.times.csv, replay.yaml);
- any other directory: tlog + video pairs by stem (`x.tlog` with `x.avi`, `x.times.csv` and, if present,
  `x.yaml`); a tlog without its video is still a flight, reported as one that cannot be judged.

A directory that is neither is searched, recursively, for flights.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from vospoof_companion.camera.files import default_times_path
from vospoof_companion.replay.run_dir import MANIFEST, is_run_dir

VIDEO_SUFFIXES = (".avi", ".mp4", ".mkv", ".mov")
FLIGHT_CONFIGS = ("config.yaml", "replay.yaml")  # the daemon's name, then simulate's


@dataclass(frozen=True)
class FlightInputs:
    """One flight's files. `problem` is set when discovery already knows it cannot be judged."""

    flight_id: str  # unique within the audit: the flight's path below its PATH argument's parent
    tlog: Path  # what replay takes: a tlog, or a run directory
    video: Path | None
    frame_times: Path | None
    config: Path | None
    inputs: tuple[Path, ...] = ()  # every file the judgement depends on but the config: the input hash's
    problem: str = ""


def discover(paths: list[Path]) -> list[FlightInputs]:
    """Every flight under `paths`, sorted by id; two flights with the same id are an error."""
    flights: dict[str, FlightInputs] = {}
    for root in paths:
        if not root.exists():
            raise FileNotFoundError(f"{root}: no such file or directory")
        base = root.resolve().parent
        for f in _flights_under(root.resolve(), base):
            if f.flight_id in flights:
                raise ValueError(
                    f"two flights would share the output folder {f.flight_id!r}: "
                    f"{flights[f.flight_id].tlog} and {f.tlog} (give their parent directory instead)"
                )
            flights[f.flight_id] = f
    return [flights[k] for k in sorted(flights)]


def _flights_under(root: Path, base: Path) -> list[FlightInputs]:
    if root.is_file():
        return [_pair(root, base)] if root.suffix == ".tlog" else []
    found = []
    for d, dirs, _ in os.walk(root):
        dirs.sort()
        here = Path(d)
        flight = flight_in_dir(here, base)
        if flight is not None:
            found.append(flight)
            dirs.clear()  # a flight directory's subfolders (its replay outputs) hold no more flights
        else:
            found += pairs_in_dir(here, base)
    return found


def flight_in_dir(d: Path, base: Path) -> FlightInputs | None:
    """The flight this directory is, else None: a run directory the daemon recorded, or one tlog and one
    video of different stems (a tlog and a video of the same stem are a pair, wherever they are, so a
    flight's id does not change when another pair joins its directory)."""
    if is_run_dir(d):
        files = (d / MANIFEST, *_regular(d.glob("*.tlog")), *_regular(d.glob("video-*")))
        recorded = d / "config.yaml"  # the configuration the run was recorded with
        return FlightInputs(_id(d, base), d, None, None, recorded if recorded.is_file() else None, files)
    tlogs = _regular(d.glob("*.tlog"))
    videos = _videos(d)
    if len(tlogs) != 1 or len(videos) != 1 or tlogs[0].stem == videos[0].stem:
        return None
    config = next((d / n for n in FLIGHT_CONFIGS if (d / n).is_file()), None)
    return _flight(_id(d, base), tlogs[0], videos[0], config)


def pairs_in_dir(d: Path, base: Path) -> list[FlightInputs]:
    """`x.tlog` + `x.<video>` pairs in one directory (not its subdirectories)."""
    return [_pair(t, base) for t in _regular(d.glob("*.tlog"))]


def _pair(tlog: Path, base: Path) -> FlightInputs:
    fid = _id(tlog.parent / tlog.stem, base)
    video = next((v for v in _videos(tlog.parent) if v.stem == tlog.stem), None)
    config = tlog.with_suffix(".yaml")
    config_path = config if config.is_file() else None
    if video is None:
        wanted = "/".join(tlog.stem + s for s in VIDEO_SUFFIXES)
        return FlightInputs(
            fid, tlog, None, None, config_path, problem=f"no video beside the tlog ({wanted})"
        )
    return _flight(fid, tlog, video, config_path)


def _flight(fid: str, tlog: Path, video: Path, config: Path | None) -> FlightInputs:
    times = default_times_path(video)
    inputs = tuple(p for p in (tlog, video, times) if p.is_file())
    return FlightInputs(fid, tlog, video, times, config, inputs)


def _regular(paths: Iterable[Path]) -> list[Path]:
    """Regular files only (a link to one too), sorted: a FIFO or a link to /dev/zero among a flight's
    files would hang the audit that reads it."""
    return sorted(p for p in paths if p.is_file())


def _videos(d: Path) -> list[Path]:
    return sorted(p for p in d.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES and p.is_file())


def _id(p: Path, base: Path) -> str:
    return p.relative_to(base).as_posix()
