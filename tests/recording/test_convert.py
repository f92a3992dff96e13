"""Bag → MCAP conversion: every message kept, identical frames read back, Foxglove reads it."""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from tests.paths import FIXTURES
from tests.recording import writers as W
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


SPOT_BAGS = ["ctu/raw.bag", "ctu/compressed.bag", "ctu/compressedDepth.bag"]
WRITTEN = {"written-ros1": 1, "written-rosbag2": 2}
MANY_CONNECTIONS = "rosbagjs/example-lz4.bag"


@pytest.fixture(scope="module")
def converted(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], tuple[Path, Path]]:
    """Convert each input once for the module: name -> (the bag, its MCAP)."""
    done: dict[str, tuple[Path, Path]] = {}

    def convert(name: str) -> tuple[Path, Path]:
        if name not in done:
            folder = tmp_path_factory.mktemp("convert")
            if name in WRITTEN:
                version = WRITTEN[name]
                src = W.write_rosbags(folder / ("in.bag" if version == 1 else "in"),
                                      _messages(True), version)
            else:
                src = REAL / name
            dst = folder / "out.topolog.mcap"
            to_mcap(src, dst)
            done[name] = (src, dst)
        return done[name]

    return convert


@pytest.mark.parametrize("bag", SPOT_BAGS)
def test_spot_bags_convert_with_every_message_and_identical_frames(
    converted: Callable[[str], tuple[Path, Path]], bag: str
) -> None:
    src_path, dst = converted(bag)
    assert [p.name for p in dst.parent.iterdir()] == [dst.name]  # no temporary left beside it
    with open_recording(dst) as rec:
        assert rec.format == "mcap"
        with open_recording(src_path) as src:
            assert rec.topics().keys() == src.topics().keys()
            for topic in src.topics():
                ours = [(t, bytes(d)) for _, t, d in rec._source.iter_raw([topic], None, None)]
                theirs = [(t, bytes(d)) for _, t, d in src._source.iter_raw([topic], None, None)]
                assert ours == theirs  # same log times, same message bytes
    if not bag.endswith("compressedDepth.bag"):
        _same_frames(src_path, dst)


@pytest.mark.parametrize("name", sorted(WRITTEN))
def test_written_bags_convert_with_generic_messages(
    converted: Callable[[str], tuple[Path, Path]], name: str
) -> None:
    src, dst = converted(name)
    _same_frames(src, dst)
    with open_recording(dst) as rec:
        ((_, msg),) = list(rec.messages("/ground_truth/place"))
        assert msg.data == "kitchen"  # type: ignore[attr-defined]
        (frame,) = list(rec.frames("/enc/bgr8", depth=None))
        assert frame.image.shape == (24, 32, 3)


def test_rosbagjs_bag_with_many_connections_converts(
    converted: Callable[[str], tuple[Path, Path]],
) -> None:
    src, dst = converted(MANY_CONNECTIONS)
    with open_recording(src) as a, open_recording(dst) as b:
        for topic in ("/rosout", "/tf", "/turtle1/pose"):
            assert [t for t, _ in a.messages(topic)] == [t for t, _ in b.messages(topic)]


@pytest.mark.foxglove_reader
@pytest.mark.parametrize("name", [*SPOT_BAGS, *sorted(WRITTEN), MANY_CONNECTIONS])
def test_converted_bags_pass_the_foxglove_reader(
    converted: Callable[[str], tuple[Path, Path]],
    name: str,
    foxglove_reader: Callable[..., subprocess.CompletedProcess[str]],
) -> None:
    foxglove_reader(converted(name)[1])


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
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".c.mcap.")]  # no temporary
