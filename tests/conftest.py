"""Flights the tests share, simulated once per test session and read-only.

Simulating a flight (its tlog and its rendered video) costs seconds; the same redirection and clean
flights serve the daemon, topology, recording, hardening and PX4 tests. Each is built once into a
directory every pytest-xdist worker of the session sees (the first worker to need it builds it under a
lock, the others wait and read it), and is checked unchanged when the session ends: a test that writes
works on `writable_copy`.
"""

from __future__ import annotations

import compileall
import dataclasses
import fcntl
import functools
import hashlib
import json
import os
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from vospoof_companion.camera.files import default_times_path
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import SimulatedFlight, simulate, video_inputs

from daemon_harness import SMALL, small_flight, small_telemetry

RECEIVER = [[0.0, "NOT_SPOOFED"], [20.0, "DETECTED"]]


@dataclass(frozen=True)
class Spec:
    scenario: str
    overrides: dict[str, Any]


# name -> the flight (320x240, the daemon tests' size); add a row rather than simulating in a test
FLIGHTS = {
    # 38 s north at 10 m/s, redirected 20 deg from 18 s on
    "attack": Spec("redirection", {"flight.legs": [[0.0, 380.0]], "spoof.onset_s": 18.0}),
    "clean": Spec("clean", {"flight.legs": [[0.0, 380.0]]}),
    # 20 s north: the signing, strict-autopilot and CLI-error tests' flight
    "short_clean": Spec("clean", {"flight.legs": [[0.0, 200.0]]}),
    # long enough after the onset for a failsafe that needs a second round of retries
    "long_attack": Spec("redirection", {"flight.legs": [[0.0, 650.0]], "spoof.onset_s": 18.0}),
    "px4_attack": Spec(
        "redirection",
        {"flight.legs": [[0.0, 380.0]], "spoof.onset_s": 18.0, "autopilot": "px4", "gps.integrity": RECEIVER},
    ),
    # a clean flight whose receiver nevertheless reports spoofing from 20 s on (the camera sees none)
    "px4_clean": Spec(
        "clean", {"flight.legs": [[0.0, 380.0]], "autopilot": "px4", "gps.integrity": RECEIVER}
    ),
    "px4_short": Spec("clean", {"flight.legs": [[0.0, 200.0]], "autopilot": "px4"}),
    # a short survey: 90 deg turns on the spot, a 2 s hover at each waypoint, frames stamped on the
    # telemetry's clock (the clock alignment's flight, and a clean flight replay must stay silent on)
    "survey": Spec(
        "survey", {"flight.legs": [[0.0, 150.0], [100.0, 150.0], [100.0, 0.0]], "flight.hover_s": 2.0}
    ),
}


def _fingerprint(d: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(p for p in d.rglob("*") if p.is_file()):
        st = f.stat()
        h.update(f"{f.relative_to(d)} {st.st_size} {st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def _dump(f: SimulatedFlight) -> str:
    return json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(f).items()})


def _load(text: str) -> SimulatedFlight:
    d = json.loads(text)
    paths = {k: Path(d[k]) for k in ("out_dir", "tlog", "video", "truth")}
    return SimulatedFlight(**{**d, **paths})


def _video_source(name: str) -> str:
    """The first row of FLIGHTS whose video is this row's (the same camera and motion; the telemetry may
    differ: an attack and its clean flight, PX4's and ArduPilot's): rendering is most of a flight's
    time, and the redirection, the clean flight and PX4's two are one video."""
    source = _row_with_video(_video_inputs(name))
    assert source is not None  # the row itself, at least
    return source


def _row_with_video(inputs: dict[str, Any]) -> str | None:
    """The first row of FLIGHTS whose video is made of these `video_inputs`, if any."""
    return next((n for n in FLIGHTS if _video_inputs(n) == inputs), None)


@functools.cache  # a scenario loaded per row once, not at every flight asked for
def _video_inputs(name: str) -> dict[str, Any]:
    spec = FLIGHTS[name]
    return video_inputs(load_scenario(spec.scenario, {**SMALL, **spec.overrides}))


def _with_video_of(flight: SimulatedFlight, camera: SimulatedFlight) -> SimulatedFlight:
    for f in (camera.video, default_times_path(camera.video)):
        shutil.copy(f, flight.out_dir / f.name)
    return dataclasses.replace(flight, frames=camera.frames)


@pytest.fixture(scope="session")
def shared_flights(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[[str], SimulatedFlight]]:
    """`shared_flights(name)`: the flight of FLIGHTS[name], built at most once per session."""
    # under xdist every worker has its own basetemp beside the others: their parent is this session's and
    # shared; without xdist the basetemp itself is (its parent holds earlier sessions' flights)
    base = tmp_path_factory.getbasetemp()
    root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "shared-flights"
    root.mkdir(exist_ok=True)
    built: dict[str, tuple[SimulatedFlight, str]] = {}

    def get(name: str) -> SimulatedFlight:
        if name not in built:
            spec = FLIGHTS[name]
            source = _video_source(name)  # built first, outside this flight's lock
            camera = None if source == name else get(source)
            out = root / name
            with open(root / f"{name}.lock", "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                done = root / f"{name}.json"  # written last: a flight a worker died building is built again
                if not done.exists():
                    shutil.rmtree(out, ignore_errors=True)
                    if camera is None:
                        flight = small_flight(out, spec.scenario, **spec.overrides)
                    else:
                        flight = _with_video_of(small_telemetry(out, spec.scenario, **spec.overrides), camera)
                    done.write_text(_dump(flight))
            flight = _load(done.read_text())
            built[name] = (flight, _fingerprint(out))
        return built[name][0]

    yield get
    changed = [n for n, (f, fp) in built.items() if _fingerprint(f.out_dir) != fp]
    assert not changed, f"tests wrote into the shared flights {changed}: use writable_copy"


@pytest.fixture
def simulate_sharing_video(
    shared_flights: Callable[[str], SimulatedFlight],
) -> Callable[[dict[str, Any], Path], SimulatedFlight]:
    """`simulate(sc, out)`, but where a row of FLIGHTS has the scenario's camera and motion (its telemetry
    may differ: a compass step, a biased baro, more GPS latency), the video is that flight's, copied,
    instead of rendered again."""

    def make(sc: dict[str, Any], out: Path) -> SimulatedFlight:
        alike = _row_with_video(video_inputs(sc))
        if alike is None:
            return simulate(sc, out)
        return _with_video_of(simulate(sc, out, video=False), shared_flights(alike))

    return make


@pytest.fixture
def writable_copy(tmp_path: Path) -> Callable[[SimulatedFlight], SimulatedFlight]:
    """A shared flight copied where a test may change it."""

    def copy(flight: SimulatedFlight) -> SimulatedFlight:
        out = tmp_path / f"copy-{flight.out_dir.name}"
        shutil.copytree(flight.out_dir, out)
        moved = {k: out / getattr(flight, k).name for k in ("tlog", "video", "truth")}
        return dataclasses.replace(flight, out_dir=out, **moved)

    return copy


@pytest.fixture(scope="session")
def attack(shared_flights: Callable[[str], SimulatedFlight]) -> SimulatedFlight:
    return shared_flights("attack")


@pytest.fixture(scope="session")
def clean(shared_flights: Callable[[str], SimulatedFlight]) -> SimulatedFlight:
    return shared_flights("clean")


@pytest.fixture(scope="session")
def short_clean(shared_flights: Callable[[str], SimulatedFlight]) -> SimulatedFlight:
    return shared_flights("short_clean")


@pytest.fixture(scope="session")
def long_attack(shared_flights: Callable[[str], SimulatedFlight]) -> SimulatedFlight:
    return shared_flights("long_attack")


@pytest.fixture(scope="session")
def px4_attack(shared_flights: Callable[[str], SimulatedFlight]) -> SimulatedFlight:
    return shared_flights("px4_attack")


@pytest.fixture(scope="session")
def px4_clean(shared_flights: Callable[[str], SimulatedFlight]) -> SimulatedFlight:
    return shared_flights("px4_clean")


@pytest.fixture(scope="session")
def survey(shared_flights: Callable[[str], SimulatedFlight]) -> SimulatedFlight:
    return shared_flights("survey")


@pytest.fixture(scope="session")
def px4_short(shared_flights: Callable[[str], SimulatedFlight]) -> SimulatedFlight:
    return shared_flights("px4_short")


# The longest files first (by their wall time on four workers sharing two cores, `pytest --durations=0`),
# so that xdist's workers, which take whole files in collection order, end together instead of one running
# the longest file alone at the end. Files not listed follow, in their usual order.
LONGEST_FIRST = (
    "test_replay.py",
    "test_daemon.py",
    "test_audit.py",
    "test_replay_logs.py",
    "test_hardening.py",
    "test_vo.py",
    "test_check.py",
    "test_clock.py",
    "test_px4.py",
    "test_short_of_cpu.py",
    "test_static.py",  # mypy without its cache, on a fresh clone
    "test_surveys.py",
    "test_camera_nav.py",
    "test_topologies.py",
    "test_turns.py",
    "test_recording.py",
    "test_bench_sitl.py",
)


def pytest_configure(config: pytest.Config) -> None:
    """OpenCV on one thread in each worker: the workers already fill the cores, and OpenCV's own pool
    only spins on frames this small (the same results: its parallel loops split rows).

    The package compiled once, before the workers start: where PYTHONDONTWRITEBYTECODE is set (as on
    these machines) every worker and every daemon or CLI process a test starts would otherwise compile
    it again from source (0.06 s of CPU a process); a compiled file is still read where none is written."""
    from vospoof_companion.cvcompat import cv2

    cv2().setNumThreads(1)
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        compileall.compile_dir(Path(__file__).parents[1] / "vospoof_companion", quiet=2)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: a file's order is kept
