"""Publish channels live to Foxglove: a Foxglove WebSocket server over the Foxglove SDK.

The SDK (``foxglove-sdk``, extra ``live``) does the protocol: ``serverInfo``, ``advertise`` of every
channel to each client as it connects, subscriptions, and the binary Message Data frames (opcode
``0x01``, subscription id, the log time we pass, payload). It keeps a bounded queue per client
(``message_backlog_size``; the oldest data message is dropped when a client is too slow), so a
slow or vanishing client never blocks :meth:`LiveChannel.publish`.

Each :class:`LiveServer` has its own SDK context: two servers in one process (tests, a demo next to
a pipeline) never share channels.
"""

from __future__ import annotations

import logging
import threading
from types import TracebackType
from typing import Any

from topolog.errors import ParameterError, TopologError
from topolog.live import _deps

log = logging.getLogger(__name__)


class _Subscriptions:
    """The SDK's server listener: who is subscribed to which channel (called from SDK threads)."""

    def __init__(self) -> None:
        self.lock = threading.Condition()
        self.by_channel: dict[int, set[int]] = {}

    def on_subscribe(self, client: Any, channel: Any) -> None:
        log.info("client %d subscribed to %s", client.id, channel.topic)
        with self.lock:
            self.by_channel.setdefault(channel.id, set()).add(client.id)
            self.lock.notify_all()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        log.info("client %d unsubscribed from %s", client.id, channel.topic)
        with self.lock:
            self.by_channel.get(channel.id, set()).discard(client.id)
            self.lock.notify_all()

    def clients(self, channel_ids: list[int] | None = None) -> set[int]:
        with self.lock:
            ids = self.by_channel if channel_ids is None else channel_ids
            return set().union(*(self.by_channel.get(c, set()) for c in ids))


class LiveChannel:
    """One published topic of a :class:`LiveServer` (made by :meth:`LiveServer.add_channel`).

    Attributes
    ----------
    topic : str
    message_encoding : str
    schema_name : str
    """

    def __init__(self, server: LiveServer, channel: Any, topic: str, message_encoding: str,
                 schema_name: str) -> None:
        self._server = server
        self._channel = channel
        self.topic = topic
        self.message_encoding = message_encoding
        self.schema_name = schema_name
        self.published = 0

    @property
    def id(self) -> int:
        """The channel id clients see in ``advertise``."""
        return int(self._channel.id())

    @property
    def subscribers(self) -> int:
        """Count the clients subscribed to this channel now."""
        return len(self._server._subs.clients([self.id]))

    def publish(self, log_time_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Send one serialized message to every subscribed client.

        Parameters
        ----------
        log_time_ns : int
            The message's log time (ns), sent as the Message Data timestamp.
        data : bytes-like
            The message, serialized in the channel's ``message_encoding``.

        Notes
        -----
        Never blocks on clients and never fails for their sake: with no subscriber the message is
        dropped, a slow client loses its oldest queued messages.
        """
        if not isinstance(data, bytes):
            data = bytes(data)
        self._channel.log(data, log_time=int(log_time_ns))
        self.published += 1

    def close(self) -> None:
        """Withdraw the channel (clients get an ``unadvertise``)."""
        self._channel.close()


class LiveServer:
    """A Foxglove WebSocket server publishing topolog's (or a log's) channels.

    Use it as a context manager; the server listens from construction until :meth:`close`.

    Parameters
    ----------
    host : str
        Interface to bind (``127.0.0.1``: this machine only; ``0.0.0.0``: every interface).
    port : int
        TCP port; 0 picks a free one (read it back from :attr:`port`).
    name : str
        Server name shown by Foxglove.
    message_backlog_size : int, optional
        Messages queued per client before the oldest is dropped (the SDK's default, 1024, when
        None).

    Raises
    ------
    MissingExtraError
        ``foxglove-sdk`` is not installed (``pip install 'topolog[live]'``).
    TopologError
        The port cannot be bound.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, *, name: str = "topolog",
                 message_backlog_size: int | None = None) -> None:
        if not 0 <= port <= 65535:
            raise ParameterError(f"--port must be 0 (any free port) to 65535, got {port}")
        foxglove = _deps.foxglove()
        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._subs = _Subscriptions()
        self._channels: list[LiveChannel] = []
        try:
            self._server = foxglove.start_server(
                name=name, host=host, port=port, context=self._context,
                server_listener=self._subs, message_backlog_size=message_backlog_size)
        except Exception as error:  # noqa: BLE001 - the SDK raises its own RuntimeError types
            raise TopologError(f"cannot start a Foxglove WebSocket server on {host}:{port} "
                               f"({error})") from None
        self.host = host
        self._closed = False

    # ------------------------------------------------------------------------------ lifecycle
    @property
    def port(self) -> int:
        """The TCP port the server listens on (the one picked when constructed with 0)."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """``ws://HOST:PORT`` to give a client (or ``tools/viewer/check.py --ws``)."""
        host = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "::1"}.get(self.host, self.host)
        if ":" in host:  # an IPv6 address goes in brackets (RFC 3986)
            host = f"[{host.strip('[]')}]"
        return f"ws://{host}:{self.port}"

    def close(self) -> None:
        """Stop the server: clients are disconnected, later publishes are dropped.

        Messages still in a client's queue are dropped too: a publisher that must deliver its
        last messages waits a moment (a second on loopback) before closing.
        """
        if self._closed:
            return
        self._closed = True
        for channel in self._channels:
            channel.close()
        self._server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ------------------------------------------------------------------------------ channels
    def add_channel(self, topic: str, *, message_encoding: str, schema_name: str,
                    schema_encoding: str, schema: bytes) -> LiveChannel:
        """Advertise a channel to current and future clients.

        Parameters
        ----------
        topic : str
        message_encoding : str
            ``cdr``, ``ros1``, ``json``, ``protobuf``, ...
        schema_name : str
            e.g. ``sensor_msgs/msg/CompressedImage`` (``""`` for a schemaless channel).
        schema_encoding : str
            ``ros2msg``, ``ros1msg``, ``jsonschema``, ``protobuf``, ... (``""`` when schemaless).
        schema : bytes
            The schema as an MCAP Schema record holds it (text as UTF-8, protobuf as a binary
            FileDescriptorSet); the SDK base64-encodes binary schemas on the wire.

        Returns
        -------
        LiveChannel
        """
        foxglove = self._foxglove
        channel = foxglove.Channel(
            topic, message_encoding=message_encoding, context=self._context,
            schema=foxglove.Schema(name=schema_name, encoding=schema_encoding, data=bytes(schema)))
        live = LiveChannel(self, channel, topic, message_encoding, schema_name)
        self._channels.append(live)
        return live

    @property
    def channels(self) -> list[LiveChannel]:
        """The channels added so far, in order."""
        return list(self._channels)

    # ------------------------------------------------------------------------------ clients
    def subscribed_clients(self) -> int:
        """Count the clients subscribed to at least one channel now."""
        return len(self._subs.clients())

    def wait_for_subscribers(self, count: int = 1, timeout: float | None = None,
                             topics: list[str] | None = None) -> bool:
        """Wait until ``count`` clients are subscribed: to each of ``topics``, or to any channel.

        Returns
        -------
        bool
            False when ``timeout`` seconds passed first.
        """
        subs = self._subs
        per_topic = (None if topics is None else
                     [[c.id for c in self._channels if c.topic == t] for t in topics])

        def enough() -> bool:
            groups = [list(subs.by_channel)] if per_topic is None else per_topic
            return all(len(set().union(*(subs.by_channel.get(c, set()) for c in group))) >= count
                       for group in groups)

        with subs.lock:
            return subs.lock.wait_for(enough, timeout)
