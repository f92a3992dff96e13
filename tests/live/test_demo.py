"""The demo server (``python -m topolog.live.demo``): a log republished at its pace."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

pytest.importorskip("foxglove", reason="foxglove-sdk (the 'live' extra) is not installed")
pytest.importorskip("websockets", reason="websockets (the 'live' extra) is not installed")

from tests.live.robot import read_messages  # noqa: E402
from tests.paths import FIXTURES, ROOT  # noqa: E402
from topolog.live import LiveClient, LiveServer  # noqa: E402
from topolog.live.demo import advertise, replay  # noqa: E402

LOG = FIXTURES / "office_pano.mcap"


def test_replay_publishes_every_message_at_its_pace_with_its_schema() -> None:
    expected = [(t, lt, d) for t, lt, d, _, _ in read_messages(LOG, ["/odom", "/camera/depth"])]
    with LiveServer("127.0.0.1", 0) as server, LiveClient(server.url, ["/odom",
                                                                      "/camera/depth"]) as client:
        channels = advertise(server, LOG, ["/odom", "/camera/depth"])
        assert sorted(c.topic for c in channels.values()) == ["/camera/depth", "/odom"]
        assert server.wait_for_subscribers(1, 5, topics=["/odom", "/camera/depth"])
        infos = {c.topic: c for c in client.channels().values()}
        assert infos["/odom"].schema_name == "nav_msgs/msg/Odometry"
        assert infos["/odom"].schema_encoding == "ros2msg" and infos["/odom"].schema
        t = time.monotonic()
        assert replay(server, LOG, speed=35.0, topics=["/odom", "/camera/depth"],
                      channels=channels) == len(expected)
        took = time.monotonic() - t
        got = []
        for topic, log_time, data in client.messages(timeout=5):
            got.append((topic, log_time, bytes(data)))
            if len(got) == len(expected):
                break
    assert got == expected
    span = (expected[-1][1] - expected[0][1]) / 1e9 / 35.0  # ~2 s
    assert took >= 0.9 * span


def test_the_demo_command_serves_a_log_to_a_client() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "topolog.live.demo", "--port", "0", "--speed", "200", "--wait",
         "--topic", "/odom", str(LOG)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith(f"serving {LOG} (1 channels) on ws://127.0.0.1:"), line
        url = line.split()[-1]
        with LiveClient(url, ["/odom"]) as client:
            got = [m[1] for m, _ in zip(client.messages(timeout=5), range(210), strict=False)]
        assert got == [lt for _, lt, _, _, _ in read_messages(LOG, ["/odom"])]
        assert proc.wait(10) == 0
        assert proc.stdout.read().strip().splitlines()[-1] == "published 210 messages"
    finally:
        proc.kill()
        proc.wait()
