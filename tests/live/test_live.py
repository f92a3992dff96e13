"""``topolog live`` against a stand-in robot (a foxglove-sdk server replaying a fixture).

It records what it computed with --record; the places must be those of the causal file run. The
robot going away and coming back, and clients of ``topolog serve`` coming and going, end nothing.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

pytest.importorskip("foxglove", reason="foxglove-sdk (the 'live' extra) is not installed")
pytest.importorskip("websockets", reason="websockets (the 'live' extra) is not installed")

from tests.live.cli import TIMEOUT_S, file_messages, running  # noqa: E402
from tests.live.robot import CAMERA as ROBOT_TOPICS  # noqa: E402
from tests.live.robot import Robot  # noqa: E402
from tests.paths import FIXTURES  # noqa: E402
from topolog.channels.messages import topic_for  # noqa: E402
from topolog.errors import TopologError  # noqa: E402
from topolog.live import LiveClient, LiveServer  # noqa: E402

LOG = FIXTURES / "office_pano.mcap"
CAMERA = ROBOT_TOPICS[0]
PLACE = topic_for(CAMERA, "place")
STATUS = topic_for(CAMERA, "status")


def _live(url: str, *extra: str) -> list[str]:
    return ["live", url, "--camera", CAMERA, "--method", "gist", "--port", "0", "--idle", "2",
            *extra]


def test_live_annotates_a_robot_and_records_what_the_file_run_writes(
    tmp_path: Path, causal_file: Path
) -> None:
    record = tmp_path / "live.mcap"
    with LiveServer("127.0.0.1", 0) as server:
        robot = Robot(server, LOG)
        with running(*_live(server.url, "--record", str(record))) as proc:
            assert server.wait_for_subscribers(1, TIMEOUT_S, topics=[CAMERA])
            robot.play(rate_hz=1000)
            code, out, err = proc.finish()
    assert code == 0, err
    assert "210 frames, 0 skipped by policy" in out and "source lost 0" in out
    assert file_messages(record, PLACE) == file_messages(causal_file, PLACE)
    assert len(file_messages(record, CAMERA, decode=False)) == 210
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary


def test_the_robot_going_away_and_coming_back_does_not_end_the_run() -> None:
    first = LiveServer("127.0.0.1", 0)
    port = first.port
    with running(*_live(first.url)) as proc:
        try:
            robot = Robot(first, LOG)
            assert first.wait_for_subscribers(1, TIMEOUT_S, topics=[CAMERA])
            half = len(robot.messages) // 2
            with LiveClient(proc.wait_url(), [STATUS]) as watcher:
                robot.play(0, half, rate_hz=1000)
                # the robot goes away only once topolog has had its frames (whatever is still on
                # the wire when a server closes is lost, and the count below would miss it);
                # topolog advertises its status channel with the first frame, and the watcher
                # subscribes then: a status message follows every frame
                sent = sum(1 for m in robot.messages[:half] if m[0] == CAMERA)
                _wait_for_frames(watcher, sent)
        finally:
            first.close()  # the robot goes away; it comes back on the same port and goes on
        with _rebind(port) as second:
            robot = Robot(second, LOG)
            assert second.wait_for_subscribers(1, TIMEOUT_S, topics=[CAMERA])
            robot.play(half, None, rate_hz=1000)
            code, out, err = proc.finish()
    assert code == 0, err
    assert "reconnected" in err
    images = sum(1 for m in robot.messages if m[0] == CAMERA)
    assert f"{images} frames" in out


def _wait_for_frames(client: LiveClient, frames: int) -> None:
    """Wait until ``client`` sees a ``status`` message counting ``frames`` frames."""
    for _, _, data in client.messages(timeout=TIMEOUT_S):
        if json.loads(bytes(data))["frames"] >= frames:
            return
    raise AssertionError(f"topolog never reported {frames} frames")


def _rebind(port: int) -> LiveServer:
    """Serve on ``port`` again, once the stopped server has let it go (the SDK stops async)."""
    deadline = time.monotonic() + TIMEOUT_S
    while True:
        try:
            return LiveServer("127.0.0.1", port)
        except TopologError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def test_clients_of_serve_may_come_and_go() -> None:
    with running("serve", str(LOG), "--method", "gist", "--speed", "40", "--port", "0",
                 "--wait", "--linger", "1") as proc:
        url = proc.wait_url()
        with LiveClient(url, [PLACE, STATUS]) as first:
            assert first.wait_for_topics([PLACE], TIMEOUT_S)
            next(iter(first.messages(timeout=TIMEOUT_S)))
        final = None
        with LiveClient(url, [STATUS]) as second:
            for _, _, data in second.messages(timeout=TIMEOUT_S):
                status = json.loads(bytes(data))
                if status["final"]:
                    final = status
                    break
        code, _, err = proc.finish()
    assert code == 0, err
    assert final is not None and final["frames"] == 210


def test_a_recording_whose_commit_fails_leaves_the_earlier_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from topolog.errors import OutputError
    from topolog.live.run import _RecordFile
    from topolog.output import AnnotationSink

    record = tmp_path / "live.mcap"
    record.write_bytes(b"yesterday's recording")  # replaced with --force, only once complete

    def fail(self: object) -> None:
        raise OutputError("disk full", record)

    monkeypatch.setattr(AnnotationSink, "commit", fail)
    with pytest.raises(OutputError, match="disk full"):
        with _RecordFile(record):
            pass
    assert record.read_bytes() == b"yesterday's recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["live.mcap"]


def test_an_interrupt_during_the_recordings_commit_is_taken_once_it_is_in_place(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import os
    import signal

    from topolog.live.run import _RecordFile
    from topolog.output import AnnotationSink

    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    real_commit = AnnotationSink.commit

    def interrupted_commit(self: AnnotationSink) -> None:
        os.kill(os.getpid(), signal.SIGINT)  # a Ctrl-C in the middle of the commit
        time.sleep(0.05)
        real_commit(self)

    monkeypatch.setattr(AnnotationSink, "commit", interrupted_commit)
    record = tmp_path / "live.mcap"
    try:
        with pytest.raises(KeyboardInterrupt):
            with _RecordFile(record):
                pass
        assert record.read_bytes()[:8] == b"\x89MCAP0\r\n"  # finished, then interrupted
        with pytest.raises(KeyboardInterrupt):  # one during the finishing: nothing written
            with _RecordFile(tmp_path / "second.mcap"):
                raise KeyboardInterrupt
    finally:
        signal.signal(signal.SIGINT, before)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["live.mcap"]
    assert "interrupted again while finishing: the recording is not written" in caplog.text
