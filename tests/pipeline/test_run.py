"""The pipeline's fast GIST path: the plain path's results, and a descriptor error at its frame.

The fast path is the gray reduced decode with descriptors computed ahead in a pool; the plain one
goes frame by frame.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator

import numpy as np
import pytest

from tests.paths import FIXTURES
from topolog.descriptors import PanoramicGist
from topolog.errors import DescriptorError
from topolog.pipeline.options import PipelineOptions, RunSpec
from topolog.pipeline.params import Parameters
from topolog.pipeline.run import _computed_ahead, _descriptors_of, _reduce_factor, run_stream
from topolog.recording import open_recording
from topolog.recording.frames import Frame, StreamInfo

FIXTURE = FIXTURES / "office_pano.mcap"


def _run(workers: int, methods: list[str]) -> dict[str, object]:
    params = Parameters().with_values({"pipeline": {"decode_workers": workers}})
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        stream = run_stream(recording, info, RunSpec(params=params), methods=methods)
    out: dict[str, object] = {"frames": stream.frame_indices}
    for name, method in stream.methods.items():
        out[name] = (method.descriptors, method.events, dict(method.extras))
    return out


@pytest.mark.parametrize("methods", [["gist"], ["gist", "bubble"]])
def test_descriptors_computed_ahead_equal_the_calling_thread_path(methods: list[str]) -> None:
    inline, pooled = _run(0, methods), _run(2, methods)
    frames = inline["frames"]
    assert isinstance(frames, np.ndarray) and frames.size > 50
    assert np.array_equal(pooled["frames"], frames)
    for name in methods:
        (a, a_events, a_extras), (b, b_events, b_extras) = inline[name], pooled[name]
        assert a.shape[0] == frames.size
        assert np.array_equal(a, b)  # bit-identical: same per-frame code, same order
        assert a_events == b_events
        assert a_extras.keys() == b_extras.keys()
        assert all(np.array_equal(a_extras[k], b_extras[k]) for k in a_extras)


def test_gist_path_decodes_gray_and_matches_the_descriptor_of_those_frames(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Spy on the reader call run_stream makes: the arguments it chose and the frames it got.
    asked: dict[str, object] = {}
    read: list[Frame] = []
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        frames = recording.frames

        def spy(topic: str, **kwargs: object) -> Iterator[Frame]:
            asked.update(kwargs, topic=topic)
            for frame in frames(topic, **kwargs):  # type: ignore[arg-type]
                read.append(frame)
                yield frame

        monkeypatch.setattr(recording, "frames", spy)
        stream = run_stream(recording, info, methods=["gist"])
    # The fixture's 256x128 panorama is the working size already: no reduction, gray, no depth.
    assert (info.width, info.height) == (256, 128)
    assert (asked["topic"], asked["reduce"], asked["gray"], asked["depth"]) == (
        info.topic, 1, True, None
    )
    assert {(f.image.shape, f.image.dtype) for f in read} == {((128, 256), np.dtype(np.uint8))}
    assert [f.index for f in read] == stream.frame_indices.tolist()
    gist = PanoramicGist()
    expected = np.stack([gist.compute(f.gray, camera=f.camera) for f in read])
    assert np.array_equal(stream.methods["gist"].descriptors, expected)
    assert {tuple(s) for s in stream.image_sizes} == {(128, 256)}


def test_reduce_factor_keeps_the_working_size() -> None:
    def info(width: int, height: int) -> StreamInfo:
        return StreamInfo("/cam", "sensor_msgs/msg/CompressedImage", "jpeg", 1, width, height)

    options = PipelineOptions()
    assert _reduce_factor(info(640, 480), options, (128, 256)) == 2  # 240x320 >= 128x256
    assert _reduce_factor(info(2048, 1024), options, (128, 256)) == 8
    assert _reduce_factor(info(300, 200), options, (128, 256)) == 1
    assert _reduce_factor(info(0, 0), options, (128, 256)) == 1
    assert _reduce_factor(info(640, 480), PipelineOptions(reduce=4), (128, 256)) == 4


def test_an_error_in_the_pool_is_raised_at_its_frame() -> None:
    def frames() -> list[Frame]:
        good = np.zeros((16, 32), np.uint8)
        good[::2] = 255
        bad = np.zeros((16, 32), np.float32)  # not uint8: GIST refuses it
        return [Frame(i, "/cam", i, i, bad if i == 5 else good) for i in range(9)]

    seen = []
    compute = functools.partial(_descriptors_of, gist=PanoramicGist(size=(16, 32)))
    # The descriptor's message is about the image; the pipeline says which frame it was.
    with pytest.raises(DescriptorError, match="^/cam frame 5: GIST needs a non-empty uint8"):
        for frame, _ in _computed_ahead(iter(frames()), compute, 2):
            seen.append(frame.index)
    assert seen == [0, 1, 2, 3, 4]
