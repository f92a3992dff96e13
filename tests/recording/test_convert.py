"""Bag → MCAP conversion: validator-clean, every message kept, identical frames read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.paths import FIXTURES
from tests.recording import writers as W
from tests.recording.helpers import validate
from tests.recording.test_roundtrip import _messages
from topolog.errors import RecordingError
from topolog.recording import open_recording
from topolog.recording.convert import to_mcap

REAL = FIXTURES / "real"


def _all_frames(path: Path) -> dict[str, list[tuple[int, int, np.ndarray, object]]]:
    out = {}
    with open_recording(path) as rec:
        for s in rec.streams():
            if s.supported and not s.is_depth:
                out[s.topic] = [(f.index, f.log_time, f.image, f.depth)
                                for f in rec.frames(s.topic)]
    return out


def _same_frames(a: Path, b: Path) -> None:
    fa, fb = _all_frames(a), _all_frames(b)
    assert fa.keys() == fb.keys() and fa
    for topic in fa:
        assert len(fa[topic]) == len(fb[topic])
        for (i, t, img, depth), (j, u, img2, depth2) in zip(fa[topic], fb[topic], strict=True):
            assert (i, t) == (j, u)
            np.testing.assert_array_equal(img, img2)
            if depth is None:
                assert depth2 is None
            else:
                np.testing.assert_array_equal(depth, depth2)


@pytest.mark.parametrize("bag", ["ctu/raw.bag", "ctu/compressed.bag", "ctu/compressedDepth.bag"])
def test_spot_bags_convert_to_valid_mcap_with_identical_frames(tmp_path: Path, bag: str) -> None:
    dst = tmp_path / "out.topolog.mcap"
    to_mcap(REAL / bag, dst)
    assert not (tmp_path / "out.topolog.mcap.tmp").exists()
    with open_recording(dst) as rec:
        assert rec.format == "mcap"
        with open_recording(REAL / bag) as src:
            assert rec.topics().keys() == src.topics().keys()
            for topic in src.topics():
                ours = [(t, bytes(d)) for _, t, d in rec._source.iter_raw([topic], None, None)]
                theirs = [(t, bytes(d)) for _, t, d in src._source.iter_raw([topic], None, None)]
                assert ours == theirs  # same log times, same message bytes
    if not bag.endswith("compressedDepth.bag"):
        _same_frames(REAL / bag, dst)
    validate(dst)


@pytest.mark.parametrize("version", [1, 2])
def test_written_bags_convert_with_generic_messages(tmp_path: Path, version: int) -> None:
    src = W.write_rosbags(tmp_path / ("in.bag" if version == 1 else "in"), _messages(True),
                          version)
    dst = tmp_path / "out.mcap"
    to_mcap(src, dst)
    _same_frames(src, dst)
    with open_recording(dst) as rec:
        ((_, msg),) = list(rec.messages("/ground_truth/place"))
        assert msg.data == "kitchen"  # type: ignore[attr-defined]
        (frame,) = list(rec.frames("/enc/bgr8", depth=None))
        assert frame.image.shape == (24, 32, 3)
    validate(dst)


def test_rosbagjs_bag_with_many_connections_converts(tmp_path: Path) -> None:
    dst = tmp_path / "ex.mcap"
    to_mcap(REAL / "rosbagjs" / "example-lz4.bag", dst)
    with open_recording(REAL / "rosbagjs" / "example-lz4.bag") as a, open_recording(dst) as b:
        for topic in ("/rosout", "/tf", "/turtle1/pose"):
            assert [t for t, _ in a.messages(topic)] == [t for t, _ in b.messages(topic)]
    validate(dst)


def test_converting_an_mcap_or_a_broken_bag_fails_cleanly(tmp_path: Path) -> None:
    mcap = W.write_ros2_mcap(tmp_path / "a.mcap", _messages(True))
    with pytest.raises(RecordingError, match="already an MCAP"):
        to_mcap(mcap, tmp_path / "b.mcap")
    cut = tmp_path / "cut.bag"
    data = (REAL / "ctu" / "raw.bag").read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError):
        to_mcap(cut, tmp_path / "c.mcap")
    assert not (tmp_path / "c.mcap").exists()
    assert not (tmp_path / "c.mcap.tmp").exists()
