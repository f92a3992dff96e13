"""A live robot as a :class:`~topolog.recording.source.Source`: the readers decode it like a file.

:class:`LiveSource` subscribes through a :class:`~topolog.live.client.LiveClient` and keeps what
arrives in a bounded buffer that every :meth:`~LiveSource.iter_raw` call reads with its own cursor.
:class:`~topolog.recording.Recording` then works unchanged: ``streams()`` peeks the first messages
of each image topic, ``frames()`` reads the image, depth and camera-info topics, and both get the
same bytes the wire parsers and decoders of the MCAP reader get.

Buffer and cursors
------------------
* A new iterator starts at the oldest buffered message; for a topic with none buffered, it first
  replays the newest message seen (like a latched topic: a ``CameraInfo`` published once is still
  found). So what ``streams()`` peeked is yielded again by the ``frames()`` that follows.
* The buffer keeps the newest ``backlog`` messages (default 256) and, beyond them, every message
  an open iterator has not reached yet, up to ``max_buffer_bytes`` (default 256 MiB) or
  ``max_buffer_messages``; past that the oldest go first and are counted in
  :attr:`LiveSource.dropped` (a consumer slower than the robot skips ahead, with a warning, instead
  of falling ever further behind).
* Waiting: an iterator with nothing to yield waits for the next message of its topics. Until it has
  yielded its first message it waits at most ``first_message_timeout`` seconds (default 5) and then
  ends, as a file with no such message would: this bounds ``streams()`` (a topic that is advertised
  but silent is listed without encoding or size) and the camera-info lookup of ``frames()``. After
  its first message an iterator waits for ever, until :meth:`LiveSource.close`.
* ``start``/``end`` filter by log time; an iterator ends at the first message of its topics logged
  after ``end``.

Times are what has been seen since the source started: ``times(topic)`` is (count, first, last).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Collection, Iterator
from typing import Any

from topolog.errors import DecodeError, RecordingError
from topolog.live.client import LiveClient, TopicFilter
from topolog.live.protocol import ChannelInfo
from topolog.recording import wire
from topolog.recording.recording import Recording
from topolog.recording.source import TopicMeta
from topolog.recording.stats import ReadStats

log = logging.getLogger(__name__)

#: Seconds between two "dropped messages" warnings.
_WARN_EVERY_S = 5.0


def topolog_topics(channel: ChannelInfo) -> bool:
    """Tell whether topolog reads a channel: images, compressed images and camera infos."""
    return wire.message_kind(channel.schema_name) is not None


class _Seen:
    __slots__ = ("count", "first", "last", "last_seq")

    def __init__(self) -> None:
        self.count = 0
        self.first = -1
        self.last = -1
        self.last_seq = -1


class LiveSource:
    """:class:`~topolog.recording.source.Source` over a Foxglove WebSocket server.

    Parameters
    ----------
    url : str
        ``ws://HOST:PORT`` of the robot's Foxglove WebSocket server (foxglove_bridge, an SDK app).
    topics : collection of str, callable or None
        Topics to subscribe to (names, or a predicate on
        :class:`~topolog.live.protocol.ChannelInfo`); None: every image, compressed image and
        camera-info channel (:func:`topolog_topics`).
    wait_topics : collection of str
        Topics that must be advertised before the constructor returns.
    connect_timeout : float or None
        Seconds to wait for the server (and ``wait_topics``) before giving up; None: for ever.
    first_message_timeout : float
        Seconds an iterator waits for its first message (see the module docstring).
    backlog, max_buffer_messages, max_buffer_bytes : int
        Buffer bounds (see the module docstring).
    client_options
        Passed to :class:`~topolog.live.client.LiveClient` (``reconnect``, ``max_backoff``, ...).

    Raises
    ------
    RecordingError
        The server was not reached, or ``wait_topics`` not advertised, within ``connect_timeout``.
    MissingExtraError
        The ``live`` extra is not installed.
    """

    format = "live"

    def __init__(self, url: str, topics: TopicFilter = None, *,
                 wait_topics: Collection[str] = (), connect_timeout: float | None = 10.0,
                 first_message_timeout: float = 5.0, backlog: int = 256,
                 max_buffer_messages: int = 100_000, max_buffer_bytes: int = 256 << 20,
                 **client_options: Any) -> None:
        self.url = url
        self.first_message_timeout = first_message_timeout
        self._backlog = max(0, backlog)
        self._max_messages = max(1, max_buffer_messages)
        self._max_bytes = max_buffer_bytes
        self._cond = threading.Condition()
        self._buf: dict[int, tuple[str, int, memoryview]] = {}
        self._base = 0
        self._next = 0
        self._bytes = 0
        self._cursors: dict[int, int] = {}
        self._next_cursor = 0
        self._seen: dict[str, _Seen] = {}
        self._latched: dict[str, tuple[int, str, int, memoryview]] = {}
        self._closed = False
        #: Messages dropped from the buffer before an open iterator reached them.
        self.dropped = 0
        self._dropped_warned = 0
        self._warned_at = 0.0
        self.client = LiveClient(url, topolog_topics if topics is None else topics,
                                 on_message=self._on_message, **client_options)
        try:
            deadline = None if connect_timeout is None else time.monotonic() + connect_timeout
            if not self.client.wait_connected(connect_timeout):
                why = self.client.last_error or "no answer"
                raise RecordingError(f"no Foxglove WebSocket server answered within "
                                     f"{connect_timeout} s ({why})", url)
            if wait_topics:
                left = None if deadline is None else max(0.0, deadline - time.monotonic())
                if not self.client.wait_for_topics(wait_topics, left):
                    missing = sorted(set(wait_topics) - set(self.client.subscribed()))
                    raise RecordingError(f"topics not advertised within {connect_timeout} s: "
                                         f"{', '.join(missing)}", url)
        except BaseException:
            self.client.close()
            raise

    # ------------------------------------------------------------------------------ receiving
    def _on_message(self, topic: str, log_time: int, data: memoryview) -> None:
        with self._cond:
            if self._closed:
                return
            seq = self._next
            self._next += 1
            self._buf[seq] = (topic, log_time, data)
            self._bytes += len(data)
            seen = self._seen.get(topic)
            if seen is None:
                seen = self._seen[topic] = _Seen()
            seen.count += 1
            if seen.first < 0 or log_time < seen.first:
                seen.first = log_time
            seen.last = max(seen.last, log_time)
            seen.last_seq = seq
            self._trim()
            self._cond.notify_all()
        if self.dropped > self._dropped_warned and time.monotonic() - self._warned_at > \
                _WARN_EVERY_S:
            log.warning("%s: the reader is slower than the robot: %d messages dropped so far",
                        self.url, self.dropped)
            self._dropped_warned = self.dropped
            self._warned_at = time.monotonic()

    def _trim(self) -> None:
        """Drop what no open iterator needs beyond the backlog, then whatever exceeds the caps."""
        buf = self._buf
        low = min(self._cursors.values(), default=self._next)
        while len(buf) > self._backlog and self._base < low:
            self._pop()
        while buf and (len(buf) > self._max_messages or self._bytes > self._max_bytes):
            self.dropped += self._base >= low  # an open iterator had not read it yet
            self._pop()

    def _pop(self) -> None:
        topic, log_time, data = self._buf.pop(self._base)
        self._bytes -= len(data)
        seen = self._seen.get(topic)
        if seen is not None and seen.last_seq == self._base:
            # the newest of its topic leaves the buffer: keep it for iterators that start later
            self._latched[topic] = (self._base, topic, log_time, data)
        self._base += 1

    # ------------------------------------------------------------------------------ Source
    def topics(self) -> dict[str, TopicMeta]:
        """Get every subscribed topic advertised so far (message type = schema name)."""
        return {t: TopicMeta(t, c.schema_name, c.encoding)
                for t, c in sorted(self.client.known_topics().items())}

    def times(self, topic: str) -> tuple[int, int, int]:
        """Get ``(messages seen, first log time, last log time)`` so far (times -1 when none)."""
        with self._cond:
            seen = self._seen.get(topic)
            return (0, -1, -1) if seen is None else (seen.count, seen.first, seen.last)

    def iter_raw(self, topics: Collection[str], start: int | None,
                 end: int | None) -> Iterator[tuple[str, int, memoryview | None]]:
        """Yield ``(topic, log_time, message)`` of ``topics`` as they arrive, until closed.

        See the module docstring for where an iterator starts, how long it waits, and ``end``.
        """
        wanted = frozenset(topics)
        if not wanted:
            return
        lo = -1 if start is None else start
        hi = None if end is None else end
        with self._cond:
            self._trim()  # what a closed iterator held back beyond the backlog goes now
            key = self._next_cursor
            self._next_cursor += 1
            pos = self._base
            self._cursors[key] = pos
            replay = sorted(v for t, v in self._latched.items()
                            if t in wanted and self._seen[t].last_seq < self._base)
        deadline = time.monotonic() + self.first_message_timeout
        yielded = False
        try:
            for _, topic, log_time, data in replay:
                if hi is not None and log_time > hi:
                    return
                if log_time >= lo:
                    yielded = True
                    yield topic, log_time, data
            while True:
                with self._cond:
                    item = None
                    while item is None:
                        if self._closed:
                            return
                        if pos < self._base:
                            pos = self._base  # dropped under us (counted in self.dropped)
                        buf = self._buf
                        while pos < self._next:
                            candidate = buf[pos]
                            pos += 1
                            if candidate[0] in wanted:
                                item = candidate
                                break
                        self._cursors[key] = pos
                        if item is not None:
                            break
                        if yielded:
                            self._cond.wait()
                        else:
                            left = deadline - time.monotonic()
                            if left <= 0:
                                return
                            self._cond.wait(left)
                topic, log_time, data = item
                if hi is not None and log_time > hi:
                    return
                if log_time < lo:
                    continue
                yielded = True
                yield topic, log_time, data
        finally:
            with self._cond:
                self._cursors.pop(key, None)

    def decoder(self, topic: str) -> Callable[[memoryview], object]:
        """Get a function decoding one message of ``topic``, as the MCAP source's does.

        ``cdr`` with mcap-ros2-support, ``ros1`` with mcap-ros1-support (both from the advertised
        schema text), ``json`` to a dict, ``protobuf`` for the image and camera types topolog
        parses.

        Raises
        ------
        DecodeError
            Unknown topic, unreadable schema, or an encoding without a decoder.
        """
        channel = self.client.known_topics().get(topic)
        if channel is None:
            raise DecodeError(f"{topic}: not advertised", self.url)
        from mcap.records import Schema

        schema = Schema(id=1, name=channel.schema_name, encoding=channel.schema_encoding,
                        data=channel.schema)
        return wire.message_decoder(topic, channel.encoding, channel.schema_name, schema,
                                    self.url)

    def close(self) -> None:
        """Disconnect and end every iterator."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self.client.close()


def open_live(url: str, topics: TopicFilter = None, **options: Any) -> Recording:
    """Open a live robot as a :class:`~topolog.recording.Recording`; use it as a context manager.

    Parameters
    ----------
    url : str
        ``ws://HOST:PORT`` of a Foxglove WebSocket server.
    topics : collection of str, callable or None
        What to subscribe to (default: every image and camera-info channel).
    **options
        Passed to :class:`LiveSource` (``wait_topics``, ``connect_timeout``,
        ``first_message_timeout``, buffer bounds, client options).

    Returns
    -------
    Recording
        ``format == "live"``; ``streams()`` lists the image topics advertised when it is first
        called (it caches, like for a file), with counts and rates seen so far.

    Raises
    ------
    RecordingError
        The server did not answer within ``connect_timeout``.
    """
    return Recording(url, LiveSource(url, topics, **options), ReadStats())
