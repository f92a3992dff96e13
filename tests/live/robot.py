"""A stand-in robot: a LiveServer republishing a fixture's camera messages with their schemas."""

from __future__ import annotations

import threading
import time
from collections.abc import Collection
from pathlib import Path

from mcap.reader import make_reader

from topolog.live import LiveChannel, LiveServer

CAMERA = ("/camera/image/compressed", "/camera/depth", "/camera/camera_info")


def read_messages(path: Path, topics: Collection[str]) -> list[tuple[str, int, bytes, object,
                                                                    object]]:
    """``(topic, log time, data, schema, channel)`` of ``topics`` in log-time order."""
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.data, s, c) for s, c, m in
                make_reader(f).iter_messages(topics=list(topics), log_time_order=True)]


class Robot:
    """Serve ``topics`` of an MCAP file on ``server``; :meth:`play` publishes a slice of them."""

    def __init__(self, server: LiveServer, path: Path, topics: Collection[str] = CAMERA) -> None:
        self.server = server
        self.messages = read_messages(path, topics)
        self.channels: dict[str, LiveChannel] = {}
        for topic, _, _, schema, channel in self.messages:
            if topic not in self.channels:
                self.channels[topic] = server.add_channel(
                    topic, message_encoding=channel.message_encoding,  # type: ignore[attr-defined]
                    schema_name=schema.name, schema_encoding=schema.encoding,  # type: ignore
                    schema=schema.data)  # type: ignore[attr-defined]

    def play(self, start: int = 0, stop: int | None = None, rate_hz: float = 500.0,
             topics: Collection[str] | None = None) -> int:
        """Publish messages ``start:stop`` (of ``topics``) at ``rate_hz``; return the count."""
        n = 0
        for topic, log_time, data, _, _ in self.messages[start:stop]:
            if topics is not None and topic not in topics:
                continue
            self.channels[topic].publish(log_time, data)
            n += 1
            time.sleep(1 / rate_hz)
        return n

    def play_in_thread(self, **kwargs: object) -> threading.Thread:
        """Run :meth:`play` in a thread (started)."""
        thread = threading.Thread(target=self.play, kwargs=kwargs, daemon=True)
        thread.start()
        return thread
