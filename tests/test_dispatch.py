"""One typed dispatch of the pipeline's inputs: `Pipeline.add` takes each sample by its type, and the
message table reads each MAVLink message into its sample."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import all as mavlink
from vospoof_companion.camera.frames import Frame
from vospoof_companion.config.build import settings
from vospoof_companion.config.loader import defaults
from vospoof_companion.mavlink.messages import SAMPLERS
from vospoof_companion.pipeline.pipeline import Pipeline, PipelineOutput
from vospoof_companion.pipeline.telemetry import (
    AltitudeSample,
    ArmedSample,
    AttitudeSample,
    GpsSample,
    IntegritySample,
    RangeSample,
    TelemetrySample,
)


class Recording(Pipeline):
    """Which input each `add` reached."""

    def __init__(self) -> None:
        s = settings(defaults())
        super().__init__(s.intrinsics, s.detector, s.vo, s.pipeline)
        self.calls: list[tuple[str, object, float | None]] = []

    def _note(self, name: str, item: object, arrival: float | None) -> PipelineOutput:
        self.calls.append((name, item, arrival))
        return PipelineOutput()

    def gps(self, s, arrival_s=None):
        return self._note("gps", s, arrival_s)

    def attitude(self, s, arrival_s=None):
        return self._note("attitude", s, arrival_s)

    def altitude(self, s, arrival_s=None):
        return self._note("altitude", s, arrival_s)

    def rangefinder(self, s, arrival_s=None):
        return self._note("rangefinder", s, arrival_s)

    def integrity(self, s, arrival_s=None):
        return self._note("integrity", s, arrival_s)

    def armed(self, s, arrival_s=None):
        return self._note("armed", s, arrival_s)

    def frame(self, f, arrival_s=None):
        return self._note("frame", f, arrival_s)


def test_add_takes_each_input_by_its_type():
    p = Recording()
    items: list[tuple[str, TelemetrySample | Frame]] = [
        ("gps", GpsSample(1.0, 47.0, 8.0, 500.0, 3)),
        ("attitude", AttitudeSample(1.0, 0.0, 0.0, 90.0)),
        ("altitude", AltitudeSample(1.0, 50.0)),
        ("rangefinder", RangeSample(1.0, 49.0)),  # an AltitudeSample too, and not the baro's
        ("integrity", IntegritySample(1.0, 0, 1, 1)),
        ("armed", ArmedSample(1.0, True)),
        ("frame", Frame(0, 1.0, np.zeros((4, 4), np.uint8))),
    ]
    for i, (_, item) in enumerate(items):
        p.add(item, 2.0 + i)
    assert p.calls == [(name, item, 2.0 + i) for i, (name, item) in enumerate(items)]


def test_each_telemetry_message_reads_into_its_sample():
    mav = mavlink.MAVLink(None)
    messages = {
        "GPS_RAW_INT": (
            mav.gps_raw_int_encode(0, 3, 470000000, 80000000, 500000, 100, 100, 0, 0, 10),
            GpsSample,
        ),
        "ATTITUDE": (mav.attitude_encode(0, 0.1, 0.0, 1.0, 0, 0, 0), AttitudeSample),
        "GLOBAL_POSITION_INT": (
            mav.global_position_int_encode(0, 0, 0, 0, 50000, 0, 0, 0, 0),
            AltitudeSample,
        ),
        "GNSS_INTEGRITY": (
            mavlink.MAVLink_gnss_integrity_message(0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0),
            IntegritySample,
        ),
        "DISTANCE_SENSOR": (
            mav.distance_sensor_encode(0, 20, 4000, 1234, 0, 0, mavlink.MAV_SENSOR_ROTATION_PITCH_270, 0),
            RangeSample,
        ),
    }
    autopilot = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    heartbeat = autopilot.heartbeat_encode(
        mavlink.MAV_TYPE_QUADROTOR,
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
        0,
        mavlink.MAV_STATE_ACTIVE,
    )
    heartbeat.pack(autopilot)  # its source: the autopilot's component
    messages["HEARTBEAT"] = (heartbeat, ArmedSample)
    assert set(SAMPLERS) == set(messages)
    for name, (msg, kind) in messages.items():
        sample = SAMPLERS[name](msg, 5.0)
        assert sample is not None and type(sample) is kind and sample.time_s == 5.0, name
