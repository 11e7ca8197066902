"""The preflight's I/O: a few seconds of the configured camera and link, recorded for the analysis.

Frames go to a video with their capture times and everything received goes to a tlog (with the time it
arrived), exactly what the daemon records, so the analysis runs the same pipeline as replay on them.
The autopilot is asked for the daemon's streams (MAV_CMD_SET_MESSAGE_INTERVAL) as soon as its HEARTBEAT
is seen, and the rates are counted from a second after that.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vospoof_companion.camera.files import VideoWriter
from vospoof_companion.camera.frames import FrameSourceError
from vospoof_companion.camera.live import Grab, ThreadedCamera
from vospoof_companion.config.build import Settings
from vospoof_companion.daemon.streams import StreamRequests
from vospoof_companion.mavlink.connection import open_link
from vospoof_companion.mavlink.messages import (
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_STATE_STANDBY,
    MAV_TYPE_ONBOARD_CONTROLLER,
    Heartbeat,
    autopilot_heartbeat,
    rangefinder_sample,
    system_time_unix_s,
)
from vospoof_companion.mavlink.tlog import TlogWriter
from vospoof_companion.nav.autopilot_params import nav_param_names

SETTLE_S = 1.0  # rates are counted from this long after the stream requests
PARAM_RETRY_S = 2.0  # camera_nav's parameters are asked for again this often until answered


@dataclass
class CameraRecord:
    name: str
    video: Path | None = None  # the frames, with <stem>.times.csv beside it
    frames: int = 0
    size: tuple[int, int] | None = None  # (width, height) as delivered
    channels: int = 0
    first_s: float = 0.0
    last_s: float = 0.0
    error: str = ""

    @property
    def fps(self) -> float:
        return (self.frames - 1) / (self.last_s - self.first_s) if self.frames > 1 else 0.0


@dataclass
class LinkRecord:
    connect: str
    tlog: Path
    heartbeat: Heartbeat | None = None
    requested: dict[str, float] = field(default_factory=dict)
    counts: Counter[str] = field(default_factory=Counter)  # from SETTLE_S after the requests
    counted_s: float = 0.0
    gps: Any = None  # the last GPS_RAW_INT
    rangefinder_m: float | None = None
    clock_offsets_s: list[float] = field(default_factory=list)  # companion clock - SYSTEM_TIME
    params: dict[str, float] = field(default_factory=dict)  # PARAM_VALUEs (failsafe camera_nav's)
    error: str = ""


def record(
    s: Settings,
    seconds: float,
    workdir: Path,
    camera: ThreadedCamera | None,
    clock: Callable[[], float] = time.time,
) -> tuple[CameraRecord, LinkRecord]:
    """Run the camera (on a thread; None: no camera to check) and the link (here) for `seconds`."""
    deadline = clock() + seconds
    cam = CameraRecord(camera.name if camera else "none")
    grabber = None
    if camera is not None:
        grabber = threading.Thread(target=_grab, args=(camera, cam, workdir, deadline, clock), daemon=True)
        grabber.start()
    link = _listen(s, workdir / "check.tlog", deadline, clock)
    if grabber is not None:
        grabber.join(timeout=seconds + 30)
    return cam, link


def _grab(camera: ThreadedCamera, rec: CameraRecord, workdir: Path, deadline: float, clock: Any) -> None:
    writer: VideoWriter | None = None
    try:
        camera.open()
        while clock() < deadline:
            got = camera.grab()
            g = got if isinstance(got, Grab) else Grab(got)
            if g.ended:
                break  # a file played to its end
            img = g.decoded()
            if img is None:
                continue  # a JPEG that does not decode: not a frame
            t = clock()
            if writer is None:
                h, w = img.shape[:2]
                rec.size, rec.channels, rec.first_s = (w, h), (1 if img.ndim == 2 else img.shape[2]), t
                rec.video = workdir / "check.avi"
                writer = VideoWriter(rec.video, w, h, 30.0)
            writer.write(img, t)
            rec.frames += 1
            rec.last_s = t
    except (FrameSourceError, OSError) as e:
        rec.error = str(e)
    finally:
        if writer is not None:
            writer.close()
        try:
            camera.release()
        except Exception:
            pass


def _listen(s: Settings, tlog: Path, deadline: float, clock: Callable[[], float]) -> LinkRecord:
    m = s.mavlink
    rec = LinkRecord(m.connect, tlog)
    try:
        # the pymavlink connection itself: a few seconds, read here message by message (recv_match)
        link: Any = open_link(m.connect, m.baud, m.system_id or 1, m.component_id, signing=m.signing)
    except ConnectionError as e:
        rec.error = str(e)
        return rec
    streams = StreamRequests(m.stream_rates_hz)
    rec.requested = dict(streams.rates_hz)
    count_from: float | None = None
    next_heartbeat = next_params = 0.0
    try:
        with TlogWriter(tlog, m.system_id or 1, m.component_id) as out:
            while (now := clock()) < deadline:
                if rec.heartbeat is not None and now >= next_heartbeat:
                    link.mav.srcSystem = rec.heartbeat.system_id
                    link.mav.send(
                        link.mav.heartbeat_encode(
                            MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_STANDBY
                        )
                    )
                    next_heartbeat = now + 1.0
                if rec.heartbeat is not None and s.failsafe.action == "camera_nav" and now >= next_params:
                    _ask_params(link, rec, s.failsafe.source_set)
                    next_params = now + PARAM_RETRY_S
                msg = link.recv_match(blocking=True, timeout=0.05)
                if msg is None or msg.get_type() == "BAD_DATA":
                    continue
                rx = clock()
                out.write_raw(rx, bytes(msg.get_msgbuf()))
                if msg.get_type() == "PARAM_VALUE":
                    name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
                    rec.params[name.rstrip("\0")] = float(msg.param_value)
                if rec.heartbeat is None and msg.get_type() == "HEARTBEAT":
                    rec.heartbeat = autopilot_heartbeat(msg)
                    if rec.heartbeat is not None:
                        _request(link, rec.heartbeat, streams)
                        count_from = rx + SETTLE_S
                if count_from is not None and rx >= count_from:
                    _note(rec, msg, rx)
                    rec.counted_s = rx - count_from
    except OSError as e:
        rec.error = str(e)
    finally:
        try:
            link.close()
        except (OSError, AttributeError):
            pass
    return rec


def _ask_params(link: Any, rec: LinkRecord, source_set: int) -> None:
    """PARAM_REQUEST_READ for what camera_nav needs and has not been answered yet."""
    hb = rec.heartbeat
    assert hb is not None
    for name in nav_param_names(hb.autopilot, source_set):
        if name not in rec.params:
            link.mav.send(
                link.mav.param_request_read_encode(hb.system_id, hb.component_id, name.encode(), -1)
            )


def _request(link: Any, hb: Heartbeat, streams: StreamRequests) -> None:
    link.mav.srcSystem = hb.system_id  # a companion shares its vehicle's system id
    for r in streams.requests:
        link.mav.send(
            link.mav.command_long_encode(
                hb.system_id,
                hb.component_id,
                MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                r.message_id,
                r.interval_us,
                0,
                0,
                0,
                0,
                0,
            )
        )


def _note(rec: LinkRecord, msg: Any, rx: float) -> None:
    kind = msg.get_type()
    assert rec.heartbeat is not None
    if msg.get_srcSystem() != rec.heartbeat.system_id:
        return
    rec.counts[kind] += 1
    if kind == "GPS_RAW_INT":
        rec.gps = msg
    elif kind == "DISTANCE_SENSOR" and (h := rangefinder_sample(msg, rx)) is not None:
        rec.rangefinder_m = h.agl_m
    elif kind == "SYSTEM_TIME" and (unix := system_time_unix_s(msg)) is not None:
        rec.clock_offsets_s.append(rx - unix)
