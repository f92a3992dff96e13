"""LiveSource + Recording against a stand-in robot: live frames decode exactly as the file's."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

pytest.importorskip("foxglove", reason="foxglove-sdk (the 'live' extra) is not installed")
pytest.importorskip("websockets", reason="websockets (the 'live' extra) is not installed")

from tests.live.robot import CAMERA, Robot, read_messages  # noqa: E402
from tests.paths import FIXTURES  # noqa: E402
from topolog.live import LiveServer, LiveSource, open_live  # noqa: E402
from topolog.recording import Frame, ReadStats, Recording, open_recording  # noqa: E402

LOG = FIXTURES / "office_pano.mcap"
IMAGE, DEPTH, INFO = CAMERA


@pytest.fixture(scope="module")
def file_frames() -> dict[int, Frame]:
    with open_recording(LOG) as rec:
        return {f.log_time: f for f in rec.frames(IMAGE)}


def _same(live: Frame, ref: Frame) -> None:
    assert (live.topic, live.log_time, live.stamp) == (ref.topic, ref.log_time, ref.stamp)
    np.testing.assert_array_equal(live.image, ref.image)
    assert live.image.dtype == ref.image.dtype
    if ref.depth is None:
        assert live.depth is None
    else:
        assert live.depth is not None
        np.testing.assert_array_equal(live.depth, ref.depth)  # NaN where NaN
    assert live.camera is not None and ref.camera is not None
    assert (live.camera.width, live.camera.height, live.camera.distortion_model,
            live.camera.panoramic) == (
        ref.camera.width, ref.camera.height, ref.camera.distortion_model, ref.camera.panoramic)
    np.testing.assert_array_equal(live.camera.K, ref.camera.K)


def _close_after(rec: Recording, thread: threading.Thread, settle: float = 0.5) -> None:
    def run() -> None:
        thread.join()
        time.sleep(settle)
        rec.close()

    threading.Thread(target=run, daemon=True).start()


@pytest.fixture
def server() -> Iterator[LiveServer]:
    with LiveServer("127.0.0.1", 0) as srv:
        yield srv


def test_live_frames_are_the_file_frames(server: LiveServer,
                                         file_frames: dict[int, Frame]) -> None:
    robot = Robot(server, LOG)
    with open_live(server.url, wait_topics=CAMERA) as rec:
        assert rec.format == "live" and rec.path == server.url
        assert server.wait_for_subscribers(1, 5, topics=list(CAMERA))
        player = robot.play_in_thread(rate_hz=600)
        streams = {s.topic: s for s in rec.streams()}
        image = streams[IMAGE]
        assert (image.encoding, image.width, image.height, image.supported) == ("jpeg", 256, 128,
                                                                               True)
        assert (image.depth_topic, image.camera_info_topic) == (DEPTH, INFO)
        assert streams[DEPTH].is_depth and streams[DEPTH].encoding == "16UC1"
        _close_after(rec, player)
        frames = list(rec.frames(IMAGE, depth="auto"))
    # loopback, 600 messages/s: nothing is lost, and what streams() peeked is yielded again
    assert [f.log_time for f in frames] == sorted(file_frames)
    assert [f.index for f in frames] == list(range(len(file_frames)))
    for frame in frames:
        _same(frame, file_frames[frame.log_time])
    assert rec.stats.frames_decoded == len(frames) and rec.stats.frames_skipped == 0


def test_a_server_that_goes_away_and_comes_back_does_not_end_the_frames(
        file_frames: dict[int, Frame]) -> None:
    first = LiveServer("127.0.0.1", 0)
    port = first.port
    robot = Robot(first, LOG)
    half = len(robot.messages) // 2
    frames: list[Frame] = []
    with open_live(first.url, wait_topics=CAMERA, min_backoff=0.02, max_backoff=0.2) as rec:
        assert first.wait_for_subscribers(1, 5, topics=list(CAMERA))
        robot.play(0, half, rate_hz=800)
        reader = threading.Thread(target=lambda: frames.extend(rec.frames(IMAGE)), daemon=True)
        reader.start()
        time.sleep(0.3)
        first.close()  # the robot goes away...
        time.sleep(0.5)
        with LiveServer("127.0.0.1", port) as second:  # ...and comes back on the same port
            again = Robot(second, LOG)
            assert second.wait_for_subscribers(1, 5, topics=list(CAMERA))
            again.play(half, None, rate_hz=800)
            time.sleep(0.5)
            assert reader.is_alive()  # still reading
            rec.close()
            reader.join(10)
    assert not reader.is_alive()
    times = [f.log_time for f in frames]
    assert times == sorted(times) and len(times) > 0.9 * len(file_frames)
    boundary = robot.messages[half][1]
    assert any(t < boundary for t in times) and any(t > boundary for t in times)
    for frame in frames:
        _same(frame, file_frames[frame.log_time])


def test_a_silent_topic_is_listed_without_encoding_after_the_first_message_timeout(
        server: LiveServer) -> None:
    Robot(server, LOG)  # advertised, never published
    with open_live(server.url, wait_topics=CAMERA, first_message_timeout=0.3) as rec:
        t = time.monotonic()
        streams = {s.topic: s for s in rec.streams()}
        assert time.monotonic() - t < 3
        assert streams[IMAGE].encoding == "" and streams[IMAGE].message_count == 0
        t = time.monotonic()
        assert list(rec.frames(IMAGE, depth=None)) == []
        assert time.monotonic() - t < 3


def test_buffer_bounds_replay_of_a_latched_camera_info_and_drops_for_a_stalled_reader(
        server: LiveServer) -> None:
    robot = Robot(server, LOG, topics=(IMAGE, INFO))
    images = [m for m in robot.messages if m[0] == IMAGE]
    info = next(m for m in robot.messages if m[0] == INFO)
    source = LiveSource(server.url, wait_topics=(IMAGE, INFO), backlog=4, max_buffer_messages=8)
    rec = Recording(server.url, source, ReadStats())
    try:
        assert server.wait_for_subscribers(1, 5, topics=[IMAGE, INFO])
        robot.channels[INFO].publish(info[1], info[2])  # a CameraInfo published once
        stalled = source.iter_raw([IMAGE], None, None)
        for _, log_time, data, _, _ in images[:20]:
            robot.channels[IMAGE].publish(log_time, data)
        deadline = time.monotonic() + 5
        while source.times(IMAGE)[0] < 20 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert source.times(IMAGE) == (20, images[0][1], images[19][1])
        assert source.times(INFO) == (1, info[1], info[1])
        assert source.dropped == 0  # the stalled iterator has not started: it holds nothing
        first = next(stalled)  # starts at the oldest buffered message (the newest 4 + info)
        assert first[1] == images[16][1]
        for _, log_time, data, _, _ in images[20:40]:
            robot.channels[IMAGE].publish(log_time, data)
        while source.times(IMAGE)[0] < 40 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert source.dropped > 0  # it stalled past the 8-message cap: the oldest went first
        assert next(stalled)[1] > images[17][1]
        stalled.close()
        threading.Timer(0.5, rec.close).start()
        frames = list(rec.frames(IMAGE, depth=None))
    finally:
        rec.close()
    # a new reader starts at the backlog, and the CameraInfo long gone from it is replayed
    assert [f.log_time for f in frames] == [m[1] for m in images[36:40]]
    assert all(f.camera is not None and f.camera.panoramic for f in frames)


def test_decoder_gives_what_the_file_decoder_gives(server: LiveServer) -> None:
    robot = Robot(server, LOG)
    source = LiveSource(server.url, wait_topics=CAMERA)
    try:
        with open_recording(LOG) as rec:
            file_source = rec._source
            for topic in CAMERA:
                data = next(m[2] for m in robot.messages if m[0] == topic)
                live = source.decoder(topic)(memoryview(data))
                ref = file_source.decoder(topic)(memoryview(data))
                assert type(live).__name__ == type(ref).__name__
                assert repr(live) == repr(ref)
    finally:
        source.close()
    assert read_messages(LOG, [INFO])[0][3].encoding == "ros2msg"  # type: ignore[attr-defined]
