"""Events the pipeline reports, with typed payloads.

Every reader (the daemon's ground-station wording, replay's summary and events.jsonl, calibrate, the
plots) gets the payload's fields by name; JSON exists only where a file is written
(`outputs/files.py`). The event types, by payload:

| type                    | payload             | when                                               |
|-------------------------|---------------------|----------------------------------------------------|
| `spoofing_declared`     | `SpoofingDeclared`  | ceil(k/2) windows voted, or a sequential test fired |
| `spoofing_cleared`      | `SpoofingCleared`   | k clean judged windows in a row, the CUSUMs at 0    |
| `vo_degraded`           | `VoDegraded`        | VO's steps stop being trustworthy (dark, no texture)|
| `vo_recovered`          | `VoRecovered`       | good frames again                                   |
| `gps_lost`              | `GpsLost`           | no 3D fix for `gps.lost_after_s`                    |
| `gps_recovered`         | `GpsRecovered`      | a 3D fix after a loss                               |
| `heading_fault`         | `HeadingFault`      | the compass's yaw stepped, the camera saw no turn  |
| `gps_latency_estimated` | `LatencyEstimated`  | the trusted period gave (or could not give) a latency |
| `clock_offset_estimated`| `ClockAligned`      | the camera clock's offset: estimated, set or recorded |
| `references_learned`    | `ReferencesLearned` | the course and speed references of this airframe   |
| `references_not_learned`| `ReferencesNotLearned` | the trusted period could not yield a reference   |
| `gnss_spoofing_state`   | `ReceiverSpoofing`  | a receiver's GNSS_INTEGRITY.spoofing_state changed |
| `turn_check`            | `TurnCheck`         | turns start (or stop) being judged, and why       |
| `camera_mirrored`       | `CameraMirrored`    | the image turns the wrong way (mirrored): not judged |
| `input_skipped`         | `InputSkipped`      | a recorded file (or its torn end) not replayed, and why |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Generic, NoReturn, TypeVar, get_args

from vospoof_companion.detection.types import StateChange


@dataclass(frozen=True)
class SpoofingDeclared:
    kind: ClassVar[str] = "spoofing_declared"
    change: StateChange
    values: dict[str, float]  # every measure of the window that completed the declaration


@dataclass(frozen=True)
class SpoofingCleared:
    kind: ClassVar[str] = "spoofing_cleared"
    change: StateChange


@dataclass(frozen=True)
class VoDegraded:
    kind: ClassVar[str] = "vo_degraded"
    reason: str


@dataclass(frozen=True)
class VoRecovered:
    kind: ClassVar[str] = "vo_recovered"
    after: str  # the problem it recovered from


@dataclass(frozen=True)
class GpsLost:
    kind: ClassVar[str] = "gps_lost"
    reason: str


@dataclass(frozen=True)
class GpsRecovered:
    kind: ClassVar[str] = "gps_recovered"
    fix_type: int


@dataclass(frozen=True)
class HeadingFault:
    kind: ClassVar[str] = "heading_fault"
    step_deg: float  # the compass yaw change the camera did not see (later headings are corrected by it)
    compass_deg: float  # the compass's yaw change between the two keyframes
    camera_deg: float  # the camera's own rotation between them


@dataclass(frozen=True)
class LatencyEstimated:
    kind: ClassVar[str] = "gps_latency_estimated"
    latency_s: float  # in use from now on
    configured_s: float
    observable: bool  # False: the flight so far could not tell, the configured latency stays
    uncertainty_s: float  # how far off latency_s may be (pipeline/timing.py); nan when not observable
    sedcp_per_point_m: float  # the mean GPS-to-camera deviation per point at `latency_s`
    at_configured_m: float  # ... and at the configured latency
    windows: int  # windows of the trusted period it was judged on
    # "course" (the GPS course against ATTITUDE yaw) or "sedcp" (the trusted windows re-judged); `why`
    # says why the course could not tell it
    method: str = "sedcp"
    why: str = ""


@dataclass(frozen=True)
class ClockAligned:
    kind: ClassVar[str] = "clock_offset_estimated"
    offset_s: float  # added to the frames' times: the camera's clock onto the telemetry's
    # "estimated" (the camera's rotation against ATTITUDE yaw), "configured" (camera.clock_offset_s,
    # --clock-offset) or "recorded" (the daemon's recording maps each frame to the autopilot's time)
    source: str
    observable: bool  # known (False: estimation failed, offset_s is 0, and `why` says why)
    turn_deg: float
    residual_deg: float
    why: str = ""
    # how far off offset_s may be: 0 when configured, from the cost curve when estimated (pipeline/
    # timing.py), nan when not known
    uncertainty_s: float = float("nan")


@dataclass(frozen=True)
class ReferencesLearned:
    kind: ClassVar[str] = "references_learned"
    references: dict[str, float]  # reference name (course_offset_deg, log_scale) -> value


@dataclass(frozen=True)
class ReferencesNotLearned:
    kind: ClassVar[str] = "references_not_learned"
    reasons: dict[str, str]  # reference name -> why the trusted period did not yield it


@dataclass(frozen=True)
class ReceiverSpoofing:
    kind: ClassVar[str] = "gnss_spoofing_state"
    receiver: int  # GNSS_INTEGRITY.id
    state: int  # GPS_SPOOFING_STATE: UNKNOWN 0, NOT_SPOOFED 1, MITIGATED 2, DETECTED 3
    was: int | None  # None: the receiver's first report (GNSS_INTEGRITY is there at all)


@dataclass(frozen=True)
class TurnCheck:
    kind: ClassVar[str] = "turn_check"
    on: bool  # turns are judged from this keyframe on (the camera-to-GPS time offset is known)
    bound_s: float | None  # the offset's uncertainty: camera clock's plus GPS latency's; None: unknown
    camera_clock_s: float | None
    gps_latency_s: float | None
    max_s: float  # detector.turn.max_timing_s
    why: str  # why not on; empty when on
    # not on, but the offset bounded: the turn CUSUM still judges the pairs of steady turns, whose
    # excess that bound cannot move (`detector.turn.max_timing_share`; `detection/window.py`)
    steady_pairs: bool = False

    @property
    def off_text(self) -> str:
        """What is (and is not) judged while off, as the STATUSTEXT and replay's summary say it."""
        return f"{self.why}; steady turns judged pair by pair" if self.steady_pairs else self.why


@dataclass(frozen=True)
class CameraMirrored:
    kind: ClassVar[str] = "camera_mirrored"
    image_deg: float  # the image's rotation (counter-clockwise) while...
    compass_deg: float  # ...the compass turned this much (clockwise): the same sense, so it is mirrored


@dataclass(frozen=True)
class InputSkipped:
    kind: ClassVar[str] = "input_skipped"
    file: str  # its name in the run directory
    why: str  # e.g. the torn last row dropped, or the whole segment skipped because it cannot be read


Payload = (
    SpoofingDeclared
    | SpoofingCleared
    | VoDegraded
    | VoRecovered
    | GpsLost
    | GpsRecovered
    | HeadingFault
    | LatencyEstimated
    | ClockAligned
    | ReferencesLearned
    | ReferencesNotLearned
    | ReceiverSpoofing
    | TurnCheck
    | CameraMirrored
    | InputSkipped
)

# in the order of the Payload union above, which is the one list of them
EVENT_TYPES = tuple(payload.kind for payload in get_args(Payload))


P = TypeVar("P", bound=Payload)


@dataclass(frozen=True)
class Event(Generic[P]):
    """Something the pipeline found, when it became known (data time) and where the GPS then was."""

    time_s: float
    lat_deg: float | None
    lon_deg: float | None
    payload: P

    @property
    def type(self) -> str:
        return self.payload.kind


def assert_never(payload: NoReturn) -> NoReturn:
    """The last case of a `match` over `Payload`: mypy reports every payload type the cases above
    missed (a new type cannot go silently unhandled), and at run time it is an error, not a None.
    (typing.assert_never is Python 3.11's; this package runs on 3.10.)"""
    raise AssertionError(f"unhandled event payload: {payload!r}")
