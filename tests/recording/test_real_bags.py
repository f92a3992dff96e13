"""Real recordings: the Spot robot bags (CTU) and the rosbag.js / rosbag2 edge-case bags."""

from __future__ import annotations

import numpy as np
import pytest

from tests.paths import FIXTURES
from topolog.errors import RecordingError
from topolog.recording import open_recording

REAL = FIXTURES / "real"
CTU = REAL / "ctu"


def _frames(bag: str) -> dict[str, np.ndarray]:
    """First image of every image stream of a Spot bag, keyed by camera name."""
    out: dict[str, np.ndarray] = {}
    with open_recording(CTU / bag) as rec:
        for s in rec.streams():
            if not s.is_depth:
                (frame,) = rec.frames(s.topic, depth=None)
                out[s.topic.split("/")[3]] = frame.image
        assert rec.stats.frames_skipped == 0
    return out


def _depth_only(bag: str) -> np.ndarray:
    """Decode the depth image of a Spot bag's depth stream through the library's decoders.

    compressedDepth.bag has no image stream to pair it with.
    """
    from topolog.recording import images, wire

    with open_recording(CTU / bag) as rec:
        (stream,) = [s for s in rec.streams() if s.is_depth]
        kind = wire.message_kind(stream.message_type) or ""
        (_, data), = [(t, d) for _, t, d in rec._source.iter_raw([stream.topic], None, None)]
    fields = wire.parse("ros1", kind, data)
    assert isinstance(fields, wire.ImageFields)
    if fields.kind == wire.RAW:
        decoded = images.decode_raw(fields.encoding, fields.width, fields.height, fields.step,
                                    fields.is_bigendian, fields.data)
    else:
        decoded = images.decode_compressed(fields.encoding, fields.data)
    assert decoded.depth is not None
    return decoded.depth


def test_spot_streams_are_listed() -> None:
    with open_recording(CTU / "compressed.bag") as rec:
        streams = {s.topic: s for s in rec.streams()}
    front = streams["/spot/camera/frontleft/image/compressed"]
    assert (front.width, front.height, front.encoding) == (640, 480, "mono8; jpeg compressed ")
    assert front.depth_topic == "/spot/depth/frontleft/image/compressed"
    assert streams["/spot/camera/hand_color/image/compressed"].depth_topic is None
    assert streams["/spot/depth/frontleft/image/compressed"].is_depth


def test_spot_jpeg_matches_raw_within_jpeg_error() -> None:
    raw = _frames("raw.bag")
    jpeg = _frames("compressed.bag")
    for name in ("frontleft", "hand_color", "hand_mono"):
        a, b = raw[name].astype(np.float64), jpeg[name].astype(np.float64)
        assert a.shape == b.shape, name
        # JPEG error: PSNR of these captures is 31-42 dB; a wrong decode is far below 25 dB
        psnr = 10 * np.log10(255.0**2 / np.mean((a - b) ** 2))
        assert psnr > 28.0, (name, psnr)
    # is_bigendian=1 on rgb8 must not swap anything; the colour order must match the JPEG's
    rgb_raw, rgb_jpeg = raw["hand_color"].astype(float), jpeg["hand_color"].astype(float)
    swapped = np.abs(rgb_raw[..., ::-1] - rgb_jpeg).mean()
    assert np.abs(rgb_raw - rgb_jpeg).mean() < swapped


def test_spot_compressed_depth_equals_raw_16uc1() -> None:
    raw = _depth_only("raw.bag")
    png = _depth_only("compressed.bag")
    cdepth = _depth_only("compressedDepth.bag")
    assert raw.shape == (240, 424)
    np.testing.assert_array_equal(cdepth, raw)
    np.testing.assert_array_equal(png, raw)
    valid = raw[np.isfinite(raw)]
    assert 0.4 < valid.min() < valid.max() < 5.0  # millimetres 485..4820 became metres


def test_rosbagjs_compressed_chunks_read_the_same() -> None:
    counts = {}
    for name in ("example-bz2.bag", "example-lz4.bag"):
        with open_recording(REAL / "rosbagjs" / name) as rec:
            assert rec.streams() == []
            counts[name] = [t for t, _ in rec.messages("/turtle1/pose")]
    assert counts["example-bz2.bag"] == counts["example-lz4.bag"]
    assert len(counts["example-bz2.bag"]) > 100


def test_rosbagjs_unsorted_chunks_come_out_in_time_order() -> None:
    with open_recording(REAL / "rosbagjs" / "example-unsorted-chunks.bag") as rec:
        got = [(t, m.data) for t, m in rec.messages("foo")]  # type: ignore[attr-defined]
    assert [t for t, _ in got] == sorted(t for t, _ in got)
    assert [d for _, d in got] == ["1", "2", "3"]


@pytest.mark.parametrize("path", ["rosbagjs/no-messages.bag", "rosbag2/empty_bag"])
def test_empty_bags_have_no_streams(path: str) -> None:
    with open_recording(REAL / path) as rec:
        assert rec.streams() == []
        with pytest.raises(RecordingError, match="no image topic"):
            list(rec.frames("/camera/image"))


@pytest.mark.parametrize(
    ("path", "message"),
    [
        ("rosbagjs/empty-file.bag", "empty"),
        ("rosbag2/no_metadata", "metadata.yaml"),
        ("rosbag2/wrong_rmw_test", "wrong_format"),
    ],
)
def test_unreadable_bags_name_the_file(path: str, message: str) -> None:
    with pytest.raises(RecordingError, match=message) as info:
        open_recording(REAL / path)
    assert str(REAL / path) in str(info.value)


def test_split_rosbag2_reads_all_parts_in_order() -> None:
    bag = REAL / "rosbag2" / "wbag_mcap"
    with open_recording(bag) as rec:
        assert rec.format == "rosbag2"
        times = [t for t, _ in rec.messages("AAA")]
    with open_recording(bag / "wbag_0.mcap") as part:
        assert part.format == "mcap"
        first_part = [t for t, _ in part.messages("AAA")]
    assert times == sorted(times)
    assert len(times) > len(first_part) > 0
