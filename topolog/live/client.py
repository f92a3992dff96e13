"""Subscribe to a robot's topics: a Foxglove WebSocket protocol v1 client (see :mod:`.protocol`).

One background thread owns the connection (``websockets``' sync client, extra ``live``). It
connects, reads ``serverInfo`` and every ``advertise``, subscribes to each wanted channel as soon as
it is advertised (a topic may appear at any time), and hands every Message Data frame on as
``(topic, log_time_ns, payload)`` in arrival order: to a callback, or to a bounded queue that
:meth:`LiveClient.messages` drains. When the server goes away the thread retries with exponential
backoff and, once connected again, subscribes afresh (channel and subscription ids are per
connection); nothing above it has to notice beyond the gap in the messages.

Back-pressure: with the queue full the connection thread waits for the consumer, so the server's
own per-client queue fills and *it* drops its oldest messages (foxglove-sdk does). Memory here is
bounded by ``queue_size`` messages.
"""

from __future__ import annotations

import logging
import queue
import re
import threading
import time
from collections.abc import Callable, Collection, Iterator
from types import TracebackType
from typing import Any

from topolog.errors import TopologError
from topolog.live import _deps, protocol
from topolog.live.protocol import ChannelInfo, ProtocolError

log = logging.getLogger(__name__)

#: ``(topic, log_time_ns, payload)``; the payload is a zero-copy view of the received frame.
Message = tuple[str, int, memoryview]
TopicFilter = Collection[str] | Callable[[ChannelInfo], bool] | None

_STATUS_LEVELS = {0: logging.INFO, 1: logging.WARNING, 2: logging.ERROR}
_UNKNOWN_CHANNEL = re.compile(r"Unknown channel ID: (\d+)")
#: Subscriptions retried per channel after an "Unknown channel ID" status (see _resubscribe).
_MAX_RESUBSCRIBE = 10


class LiveClient:
    """A Foxglove WebSocket client that subscribes to topics and yields their messages.

    It starts connecting when constructed; use it as a context manager (or call :meth:`close`).

    Parameters
    ----------
    url : str
        ``ws://HOST:PORT`` (or ``wss://``) of a Foxglove WebSocket server: foxglove_bridge, a
        Foxglove SDK server, :class:`~topolog.live.LiveServer`.
    topics : collection of str, callable or None
        What to subscribe to: these topic names, the channels for which the callable returns
        True, or (None) every advertised channel.
    on_message : callable, optional
        Called with ``(topic, log_time_ns, payload)`` for each message, in the connection thread
        (keep it short). Without it messages go to the queue read by :meth:`messages`.
    queue_size : int
        Messages held for :meth:`messages` before the connection waits for the consumer.
    reconnect : bool
        Retry when the connection fails or is lost (else the client stops).
    min_backoff, max_backoff : float
        Seconds before the first retry, doubled per failed attempt up to ``max_backoff``; reset by
        a successful connection.
    open_timeout : float
        Seconds one connection attempt (TCP and WebSocket handshake) may take.
    ping_interval : float or None
        Seconds between keep-alive pings; a server that stops answering for ``2 * ping_interval``
        counts as gone (a robot that drops off the network without closing its sockets).
    max_message_bytes : int
        Largest frame accepted (raw 4K images are ~25 MB); a larger one ends the connection.

    Raises
    ------
    MissingExtraError
        ``websockets`` is not installed (``pip install 'topolog[live]'``).
    """

    def __init__(self, url: str, topics: TopicFilter = None, *,
                 on_message: Callable[[str, int, memoryview], None] | None = None,
                 queue_size: int = 1024, reconnect: bool = True, min_backoff: float = 0.1,
                 max_backoff: float = 2.0, open_timeout: float = 5.0,
                 ping_interval: float | None = 5.0,
                 max_message_bytes: int = 256 << 20) -> None:
        self._ws_client = _deps.websockets_sync_client()
        from websockets.exceptions import ConnectionClosed, InvalidURI

        self._closed_error: type[Exception] = ConnectionClosed
        self._fatal: tuple[type[Exception], ...] = (InvalidURI, TypeError, ValueError)
        self.url = url
        self._wanted = topics
        self._on_message = on_message
        self._queue: queue.Queue[Message] = queue.Queue(maxsize=max(1, queue_size))
        self._reconnect = reconnect
        self._min_backoff = min_backoff
        self._max_backoff = max(min_backoff, max_backoff)
        self._open_timeout = open_timeout
        self._ping_interval = ping_interval
        self._max_bytes = max_message_bytes
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._ws: Any = None
        self._channels: dict[int, ChannelInfo] = {}
        self._subs: dict[int, ChannelInfo] = {}
        self._sub_of: dict[int, int] = {}
        self._known: dict[str, ChannelInfo] = {}
        self._next_sub = 0
        self._retries: dict[int, int] = {}
        #: ``serverInfo`` of the current (or last) connection.
        self.server_info: dict[str, Any] = {}
        #: The subprotocol the server chose (``foxglove.sdk.v1`` or ``foxglove.websocket.v1``).
        self.subprotocol: str | None = None
        #: Successful connections so far (``> 1`` after a reconnection).
        self.connections = 0
        #: Messages received, and frames that did not parse (logged, skipped).
        self.received = 0
        self.malformed = 0
        #: Latest Time message (ns), -1 when the server sends none.
        self.server_time = -1
        #: Why the last connection attempt failed or the last connection ended.
        self.last_error = ""
        self._connected = False
        self._thread = threading.Thread(target=self._run, name="topolog-live-client",
                                        daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------------------ lifecycle
    def close(self, timeout: float = 5.0) -> None:
        """Stop: close the connection, end :meth:`messages`, join the thread."""
        self._stop.set()
        with self._cond:
            ws = self._ws
            self._cond.notify_all()
        if ws is not None:
            try:
                ws.close()
            except Exception:  # noqa: BLE001 - closing a broken socket may raise anything
                pass
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` was called (or the client gave up, ``reconnect=False``)."""
        return self._stop.is_set()

    def __enter__(self) -> LiveClient:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ------------------------------------------------------------------------------ state
    @property
    def connected(self) -> bool:
        """True while a connection is open."""
        return self._connected

    def channels(self) -> dict[int, ChannelInfo]:
        """Get the channels advertised on the current connection, by channel id."""
        with self._cond:
            return dict(self._channels)

    def known_topics(self) -> dict[str, ChannelInfo]:
        """Get every wanted topic advertised since the start (latest advertisement of each)."""
        with self._cond:
            return dict(self._known)

    def subscribed(self) -> list[str]:
        """List the topics subscribed on the current connection."""
        with self._cond:
            return sorted({c.topic for c in self._subs.values()})

    def wait_connected(self, timeout: float | None = None) -> bool:
        """Wait until the server's ``serverInfo`` has been read; False on timeout or close."""
        with self._cond:
            return self._cond.wait_for(lambda: self._connected or self._stop.is_set(),
                                       timeout) and self._connected

    def wait_for_topics(self, topics: Collection[str], timeout: float | None = None) -> bool:
        """Wait until every one of ``topics`` is subscribed; False on timeout or close."""
        want = set(topics)

        def ready() -> bool:
            return self._stop.is_set() or want <= {c.topic for c in self._subs.values()}

        with self._cond:
            return self._cond.wait_for(ready, timeout) and not self._stop.is_set()

    # ------------------------------------------------------------------------------ messages
    def messages(self, timeout: float | None = None) -> Iterator[Message]:
        """Yield ``(topic, log_time_ns, payload)`` in arrival order until closed.

        Parameters
        ----------
        timeout : float, optional
            Also stop after this many seconds without a message.

        Raises
        ------
        TopologError
            When the client was built with ``on_message`` (messages go there instead).
        """
        if self._on_message is not None:
            raise TopologError("this client hands its messages to on_message", self.url)
        idle_since = time.monotonic()
        while True:
            try:
                item = self._queue.get(timeout=0.1)
            except queue.Empty:
                if self._stop.is_set():
                    return
                if timeout is not None and time.monotonic() - idle_since > timeout:
                    return
                continue
            idle_since = time.monotonic()
            yield item

    # ------------------------------------------------------------------------------ thread
    def _run(self) -> None:
        backoff = self._min_backoff
        attempts = 0
        while not self._stop.is_set():
            try:
                ws = self._ws_client.connect(
                    self.url, subprotocols=list(protocol.SUBPROTOCOLS), compression=None,
                    open_timeout=self._open_timeout, ping_interval=self._ping_interval,
                    ping_timeout=self._ping_interval and 2 * self._ping_interval,
                    close_timeout=1.0, max_size=self._max_bytes)
            except self._fatal as error:  # a bad URL or option: retrying cannot help
                self.last_error = f"{type(error).__name__}: {error}"
                log.error("%s: cannot connect (%s)", self.url, self.last_error)
                break
            except Exception as error:  # noqa: BLE001 - OSError, TimeoutError, handshake errors
                attempts += 1
                self.last_error = f"{type(error).__name__}: {error}"
                level = logging.WARNING if attempts == 1 else logging.DEBUG
                log.log(level, "%s: cannot connect (%s); retrying", self.url, self.last_error)
                if not self._reconnect:
                    break
                self._stop.wait(backoff)
                backoff = min(2 * backoff, self._max_backoff)
                continue
            attempts = 0
            backoff = self._min_backoff
            with self._cond:
                self._ws = ws
            if self._stop.is_set():  # closed while it connected
                with ws:  # (closes it; websockets >= 17 warns at a close() outside the context)
                    pass
                break
            self.subprotocol = ws.subprotocol
            try:
                with ws:  # closes it on the way out (websockets >= 17 wants the context form)
                    self._serve(ws)
            except self._closed_error as error:
                self.last_error = f"connection closed ({error})"
            except Exception as error:  # noqa: BLE001 - a broken socket, never a crash
                self.last_error = f"{type(error).__name__}: {error}"
                log.warning("%s: connection failed (%s)", self.url, self.last_error)
            finally:
                self._lost()
            if not self._stop.is_set():
                log.warning("%s: server went away (%s); reconnecting", self.url, self.last_error)
            if not self._reconnect:
                break
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    def _lost(self) -> None:
        with self._cond:
            self._ws = None
            self._connected = False
            self._channels.clear()
            self._subs.clear()
            self._sub_of.clear()
            self._retries.clear()
            self._cond.notify_all()

    def _serve(self, ws: Any) -> None:
        while not self._stop.is_set():
            frame = ws.recv()
            if isinstance(frame, str):
                self._text(ws, frame)
            elif frame[:1] == b"\x01":
                self._data(frame)
            elif frame[:1] == b"\x02":
                try:
                    self.server_time = protocol.parse_time(frame)
                except ProtocolError:
                    self.malformed += 1

    def _text(self, ws: Any, text: str) -> None:
        try:
            msg = protocol.parse_text(text)
        except ProtocolError as error:
            self.malformed += 1
            log.warning("%s: %s", self.url, error)
            return
        op = msg["op"]
        if op == "serverInfo":
            with self._cond:
                self.server_info = msg
                self.connections += 1
                self._connected = True
                self._cond.notify_all()
            if self.connections > 1:
                log.warning("%s: reconnected", self.url)
            else:
                log.info("%s: connected to %r (subprotocol %s)", self.url, msg.get("name"),
                         self.subprotocol)
        elif op == "advertise":
            self._advertise(ws, msg.get("channels"))
        elif op == "unadvertise":
            ids = msg.get("channelIds")
            with self._cond:
                for cid in ids if isinstance(ids, list) else []:
                    self._channels.pop(cid, None)
                    sub = self._sub_of.pop(cid, None)
                    if sub is not None:
                        self._subs.pop(sub, None)
                self._cond.notify_all()
        elif op == "status":
            text = str(msg.get("message", ""))
            unknown = _UNKNOWN_CHANNEL.match(text)
            if unknown is not None and self._resubscribe(ws, int(unknown.group(1))):
                return
            level = _STATUS_LEVELS.get(msg.get("level", 0), logging.INFO)
            log.log(level, "%s: server status: %s", self.url, text)
        else:
            log.debug("%s: ignoring %s", self.url, op)

    def _resubscribe(self, ws: Any, channel_id: int) -> bool:
        """Subscribe again to an advertised channel the server called unknown; False: give up.

        foxglove-sdk 0.30 can advertise a channel added while a client connects before that
        client's session knows it, and then refuses the subscription ("Unknown channel ID").
        """
        with self._cond:
            channel = self._channels.get(channel_id)
            sub = self._sub_of.pop(channel_id, None)
            if sub is not None:
                self._subs.pop(sub, None)
            tries = self._retries[channel_id] = self._retries.get(channel_id, 0) + 1
            if channel is None or sub is None or tries > _MAX_RESUBSCRIBE:
                return False
            sub = self._next_sub
            self._next_sub += 1
            self._subs[sub] = channel
            self._sub_of[channel_id] = sub
        log.debug("%s: subscribing again to %s", self.url, channel.topic)
        self._stop.wait(0.02 * tries)
        ws.send(protocol.subscribe([(sub, channel_id)]))
        return True

    def _wants(self, channel: ChannelInfo) -> bool:
        wanted = self._wanted
        if wanted is None:
            return True
        if callable(wanted):
            return bool(wanted(channel))
        return channel.topic in wanted

    def _advertise(self, ws: Any, channels: Any) -> None:
        pairs: list[tuple[int, int]] = []
        with self._cond:
            for obj in channels if isinstance(channels, list) else []:
                try:
                    channel = protocol.parse_channel(obj)
                except ProtocolError as error:
                    self.malformed += 1
                    log.warning("%s: %s", self.url, error)
                    continue
                self._channels[channel.id] = channel
                if channel.id in self._sub_of or not self._wants(channel):
                    continue
                previous = self._known.get(channel.topic)
                if previous is not None and (previous.schema_name, previous.encoding,
                                             previous.schema) != (channel.schema_name,
                                                                  channel.encoding,
                                                                  channel.schema):
                    log.warning("%s: %s is now advertised as %s (%s), was %s (%s)", self.url,
                                channel.topic, channel.schema_name, channel.encoding,
                                previous.schema_name, previous.encoding)
                self._known[channel.topic] = channel
                sub = self._next_sub
                self._next_sub += 1
                self._subs[sub] = channel
                self._sub_of[channel.id] = sub
                pairs.append((sub, channel.id))
        if pairs:
            ws.send(protocol.subscribe(pairs))
        with self._cond:
            self._cond.notify_all()

    def _data(self, frame: bytes) -> None:
        try:
            sub, log_time, payload = protocol.parse_message_data(frame)
        except ProtocolError:
            self.malformed += 1
            return
        channel = self._subs.get(sub)
        if channel is None:  # unsubscribed or unadvertised while the frame was on its way
            return
        self.received += 1
        if self._on_message is not None:
            try:
                self._on_message(channel.topic, log_time, payload)
            except Exception:  # noqa: BLE001 - a consumer bug must not drop the connection
                log.exception("%s: on_message failed on %s", self.url, channel.topic)
            return
        item = (channel.topic, log_time, payload)
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:
                continue
