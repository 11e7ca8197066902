"""The synthetic SITL camera says nothing until it knows where the vehicle is and its ground is built."""

import asyncio
import itertools
import time

import pytest
from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.cvcompat import cv2
from vospoof_companion.sim.live_camera import EXTRAPOLATE_S, SyntheticLiveCamera, Truth, truth_at
from vospoof_companion.vo.quality import QualityLimits, frame_problem


@pytest.mark.realtime
def test_no_frame_before_the_first_true_position_then_textured_frames_without_a_gap():
    got: list[Frame] = []
    cam = SyntheticLiveCamera(Intrinsics.nominal(320, 240), fps=10.0, stabilized=True)

    async def main() -> None:
        cam.start(asyncio.get_running_loop(), got.append)
        deadline = time.time() + 30
        while cam._camera is None and time.time() < deadline:  # the ground, built when the camera opens
            await asyncio.sleep(0.1)
        await asyncio.sleep(1.0)
        assert got == [] and cam.failures == 0 and cam.last_frame_wall is None  # quiet, not stalled
        cam.update_truth(-35.363, 149.165, 40.0, 30.0, 0.0, 0.0)
        await asyncio.sleep(1.5)
        cam.stop()

    asyncio.run(main())
    assert len(got) >= 8
    gaps = [b.time_s - a.time_s for a, b in itertools.pairwise(got)]
    assert max(gaps) < 0.5  # the first frame was not followed by seconds of ground building
    gray = cv2().cvtColor(got[0].image, cv2().COLOR_BGR2GRAY)
    assert frame_problem(gray, None, 0, QualityLimits())[0] == ""  # not dark, not textureless


def test_a_frame_is_rendered_where_the_vehicle_is_at_its_time_not_where_it_was():
    # SIMSTATE 0.1 s apart, 1e-5 deg north each (about 1.1 m: 11 m/s); a busy loop renders 0.4 s later
    before = Truth(10.0, -35.0, 149.0, 40.0, 0.0, 0.0, 0.0)
    last = Truth(10.1, -35.0 + 1e-5, 149.0, 40.0, 0.0, 0.0, 0.0)
    lat, lon = truth_at(last, before, 10.5)
    assert lat == pytest.approx(-35.0 + 5e-5) and lon == pytest.approx(149.0)
    assert truth_at(last, before, 60.0)[0] == pytest.approx(-35.0 + 1e-5 + 1e-4 * EXTRAPOLATE_S)  # bounded
    assert truth_at(last, None, 10.5) == (last.lat, last.lon)
