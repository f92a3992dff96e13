"""``topolog live`` on a robot whose camera sends H.264 (``foxglove.CompressedVideo``).

A live subscription starts wherever the robot's stream is: inside a group of pictures, so the frames
before the next keyframe cannot decode and are skipped; every frame after it is annotated.
"""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("foxglove", reason="foxglove-sdk (the 'live' extra) is not installed")
pytest.importorskip("websockets", reason="websockets (the 'live' extra) is not installed")

from tests.live.cli import TIMEOUT_S, file_messages, running  # noqa: E402
from tests.live.robot import Robot  # noqa: E402
from tests.recording.test_video import NS, TOPIC, _corridor, _messages  # noqa: E402
from tests.recording.writers import encode_video, write_foxglove_mcap  # noqa: E402
from topolog.channels.messages import topic_for  # noqa: E402
from topolog.live import LiveServer  # noqa: E402


def test_live_annotates_an_h264_camera_from_its_first_keyframe(tmp_path: Path) -> None:
    packets = encode_video(_corridor(), "h264", gop=10)
    log = write_foxglove_mcap(tmp_path / "robot.mcap", _messages(packets, period=NS // 2),
                              "protobuf")
    record = tmp_path / "live.mcap"
    with LiveServer("127.0.0.1", 0) as server:
        robot = Robot(server, log, topics=[TOPIC])
        args = ["live", server.url, "--camera", TOPIC, "--method", "place", "--port", "0",
                "--idle", "2", "--record", str(record)]
        with running(*args) as proc:
            assert server.wait_for_subscribers(1, TIMEOUT_S, topics=[TOPIC])
            robot.play(start=3, rate_hz=200)  # the robot was already streaming: joined mid-GOP
            code, out, err = proc.finish()
    assert code == 0, err
    # 81 messages reach topolog; the 7 before the keyframe of message 10 cannot decode
    assert "74 frames" in out, out
    assert "keyframe" in err, err
    assert len(file_messages(record, TOPIC, decode=False)) == 81
    # every message gets its overlay, as in a file: the 7 that cannot decode an empty one
    assert len(file_messages(record, topic_for(TOPIC, "place_overlay"), decode=False)) == 81
