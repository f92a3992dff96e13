"""``Recording.frames(gray=True)``: colour streams come out as luma, as a colour decode made gray.

That holds at any reduce factor, in the calling thread or the decode pool.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.recording import writers as W
from topolog.recording import open_recording


def _scene(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (30, 40, 3)).astype(np.uint8)
    return cv2.resize(cv2.GaussianBlur(small, (0, 0), 1.0), (160, 120))


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    msgs = []
    for i in range(3):
        rgb = _scene(i)
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assert ok
        t = 1_000_000_000 + i * 100_000_000
        msgs.append(W.compressed_msg("/cam/image/compressed", t, "jpeg", jpeg.tobytes()))
        msgs.append(W.raw_msg("/raw/image", t, "rgb8", rgb))
    return W.write_ros2_mcap(tmp_path_factory.mktemp("gray") / "gray.mcap", msgs)


@pytest.mark.parametrize("topic", ["/cam/image/compressed", "/raw/image"])
@pytest.mark.parametrize("reduce", [1, 2])
@pytest.mark.parametrize("workers", [0, 2])
def test_gray_frames_are_the_luma_of_the_colour_frames(
    log: Path, topic: str, reduce: int, workers: int
) -> None:
    with open_recording(log) as rec:
        colour = list(rec.frames(topic, depth=None, reduce=reduce, workers=workers))
        gray = list(rec.frames(topic, depth=None, reduce=reduce, workers=workers, gray=True))
    assert [f.index for f in gray] == [f.index for f in colour] == [0, 1, 2]
    for c, g in zip(colour, gray, strict=True):
        assert c.image.ndim == 3
        assert g.image.ndim == 2 and g.image.dtype == np.uint8
        assert g.image.shape == c.image.shape[:2]
        # libjpeg's gray decode skips the chroma planes; the luma weights are the same BT.601
        # ones, so only rounding (and the chroma upsampling of the colour path) differ.
        diff = np.abs(g.image.astype(int) - c.gray.astype(int))
        assert diff.mean() < 1.5 and diff.max() <= 12


@pytest.mark.parametrize("topic", ["/cam/image/compressed", "/raw/image"])
@pytest.mark.parametrize("workers", [0, 2])
def test_luma_is_exactly_the_gray_decode_alongside_colour(
    log: Path, topic: str, workers: int
) -> None:
    with open_recording(log) as recording:
        gray = list(recording.frames(topic, reduce=2, gray=True, workers=workers))
        both = list(recording.frames(topic, reduce=1, luma_reduce=2, workers=workers))
        plain = list(recording.frames(topic))
    assert len(gray) == len(both) == 3
    for g, b in zip(gray, both, strict=True):
        assert b.image.ndim == 3 and b.image.shape[:2] == (120, 160)  # the colour frame
        assert b.luma is not None and np.array_equal(b.luma, g.image)  # bit-identical luma
        assert b.gray is b.luma
    assert all(f.luma is None for f in plain)
