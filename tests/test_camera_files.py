"""Frame sources over real files: a video written by OpenCV with its times CSV, a directory of images."""

import numpy as np
import pytest
from vospoof_companion.camera.files import (
    ImageDirSource,
    VideoFileSource,
    VideoWriter,
    default_times_path,
    read_times_csv,
)
from vospoof_companion.camera.frames import FrameSourceError, ReadAhead
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.cvcompat import cv2
from vospoof_companion.sim.ground import make_ground
from vospoof_companion.sim.motion import Leg, simulate_motion
from vospoof_companion.sim.render import SyntheticCamera
from vospoof_companion.sim.synthetic_source import SyntheticSource

T0 = 1.8e9


def synthetic_frames(n=12):
    m = simulate_motion([Leg(30, 0, 10.0)], agl=60.0, t0=T0)
    intr = Intrinsics.nominal(320, 240)
    src = SyntheticSource(
        SyntheticCamera(make_ground((-80, 120), (-80, 80)), intr, noise_sigma=1.0), m, fps=10
    )
    return [f for f, _ in zip(src.frames(), range(n), strict=False)]


def test_video_round_trip_keeps_times_and_images(tmp_path):
    frames = synthetic_frames()
    w = VideoWriter(tmp_path / "camera.avi", 320, 240, 10.0)
    for f in frames:
        w.write(f.image, f.time_s)
    w.close()
    assert default_times_path(tmp_path / "camera.avi").name == "camera.times.csv"
    src = VideoFileSource(tmp_path / "camera.avi")
    back = list(src.frames())
    src.close()
    assert [f.time_s for f in back] == pytest.approx([f.time_s for f in frames], abs=1e-6)
    assert [f.index for f in back] == list(range(len(frames)))
    # MJPG at quality 95: close to the original, not bit-exact
    diff = np.mean(
        [np.abs(a.image.astype(int) - b.image.astype(int)).mean() for a, b in zip(frames, back, strict=True)]
    )
    assert diff < 5.0


def test_times_csv_errors_name_the_file_and_line(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("frame,time\n0,1\n")
    with pytest.raises(FrameSourceError, match="header"):
        read_times_csv(p)
    p.write_text("frame,time_unix_s\n0,1.0\n1,0.5\n")
    with pytest.raises(FrameSourceError, match=r"t\.csv:3: time 0\.5 is not after"):
        read_times_csv(p)
    p.write_text("frame,time_unix_s\n0,1.0\n2,2.0\n")
    with pytest.raises(FrameSourceError, match="out of sequence"):
        read_times_csv(p)
    p.write_text("frame,time_unix_s\n0,abc\n")
    with pytest.raises(FrameSourceError, match=r"t\.csv:2"):
        read_times_csv(p)


def test_missing_video_or_times_is_a_clear_error(tmp_path):
    with pytest.raises(FrameSourceError, match="no such video"):
        VideoFileSource(tmp_path / "nope.avi")
    (tmp_path / "v.avi").write_bytes(b"not a video")
    with pytest.raises(FrameSourceError, match=r"v\.times\.csv: cannot read"):
        VideoFileSource(tmp_path / "v.avi")


def test_garbage_video_is_reported(tmp_path):
    (tmp_path / "v.avi").write_bytes(b"\0" * 1000)
    (tmp_path / "v.times.csv").write_text("frame,time_unix_s\n0,1.0\n")
    try:
        src = VideoFileSource(tmp_path / "v.avi")
    except FrameSourceError as e:
        assert "cannot open" in str(e)
    else:
        assert list(src.frames()) == []


def test_image_directory(tmp_path):
    frames = synthetic_frames(5)
    for f in frames:
        cv2().imwrite(str(tmp_path / f"img_{f.index:04d}.png"), f.image)
    (tmp_path / "times.csv").write_text(
        "frame,time_unix_s\n" + "".join(f"{f.index},{f.time_s}\n" for f in frames)
    )
    back = list(ImageDirSource(tmp_path).frames())
    assert len(back) == 5 and all((a.image == b.image).all() for a, b in zip(frames, back, strict=True))
    assert back[3].time_s == frames[3].time_s
    (tmp_path / "times.csv").write_text("frame,time_unix_s\n0,1.0\n")
    with pytest.raises(FrameSourceError, match="5 images but only 1 frame times"):
        ImageDirSource(tmp_path)


def test_renderer_is_deterministic_and_follows_the_pose():
    a = synthetic_frames(3)
    b = synthetic_frames(3)
    assert all((x.image == y.image).all() for x, y in zip(a, b, strict=True))
    assert not (a[0].image == a[2].image).all()


def test_reduced_decode_gives_grey_frames_at_the_working_size(tmp_path):
    frames = synthetic_frames(6)
    w = VideoWriter(tmp_path / "camera.avi", 320, 240, 10.0)
    for f in frames:
        w.write(f.image, f.time_s)
    w.close()
    full = list(VideoFileSource(tmp_path / "camera.avi").frames())
    half = list(VideoFileSource(tmp_path / "camera.avi", reduce=2).frames())
    assert [f.time_s for f in half] == [f.time_s for f in full]
    cv = cv2()
    for a, b in zip(full, half, strict=True):
        assert b.image.shape == (120, 160)
        ref = cv.resize(cv.cvtColor(a.image, cv.COLOR_BGR2GRAY), (160, 120), interpolation=cv.INTER_AREA)
        assert np.abs(ref.astype(int) - b.image.astype(int)).mean() < 3.0
    with pytest.raises(ValueError, match="reduce"):
        VideoFileSource(tmp_path / "camera.avi", reduce=3)


def test_read_ahead_gives_the_same_frames_and_stops_with_the_source(tmp_path):
    """Replay's decode in a thread of its own (`ReadAhead`): the same frames, in order, as read in
    line; closed half-way, its thread (blocked on a full queue) ends before the capture is released."""
    frames = synthetic_frames(10)
    w = VideoWriter(tmp_path / "camera.avi", 320, 240, 10.0)
    for f in frames:
        w.write(f.image, f.time_s)
    w.close()
    inline = list(VideoFileSource(tmp_path / "camera.avi", reduce=2).frames())
    src = VideoFileSource(tmp_path / "camera.avi", reduce=2)
    ahead = list(src.frames(ahead=3))
    src.close()
    assert [f.index for f in ahead] == [f.index for f in inline] == list(range(10))
    same = [np.array_equal(a.image, b.image) and a.jpeg == b.jpeg for a, b in zip(ahead, inline, strict=True)]
    assert all(same)
    src = VideoFileSource(tmp_path / "camera.avi", reduce=2)
    it = src.frames(ahead=2)
    assert next(it).index == 0
    assert src._ahead is not None
    thread = src._ahead._thread
    src.close()
    assert not thread.is_alive()


def test_read_ahead_raises_the_iterators_error_in_its_place():
    def items():
        yield 1
        yield 2
        raise FrameSourceError("camera.avi: torn")

    got = []
    with pytest.raises(FrameSourceError, match="torn"):
        for x in ReadAhead(items(), 1):
            got.append(x)
    assert got == [1, 2]
