"""LiveServer and LiveClient over loopback.

Advertisements, ordered intact messages, clients and servers that come and go.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from collections.abc import Iterator

import pytest

pytest.importorskip("foxglove", reason="foxglove-sdk (the 'live' extra) is not installed")
pytest.importorskip("websockets", reason="websockets (the 'live' extra) is not installed")

from topolog.live import LiveChannel, LiveClient, LiveServer  # noqa: E402

POINT_SCHEMA = {"title": "Point", "type": "object",
                "properties": {"x": {"type": "number"}, "y": {"type": "number"}}}
LABEL_SCHEMA = {"title": "Label", "type": "object", "properties": {"text": {"type": "string"}}}


@pytest.fixture
def server() -> Iterator[LiveServer]:
    with LiveServer("127.0.0.1", 0) as srv:
        yield srv


def _json_channel(server: LiveServer, topic: str, schema: dict[str, object]) -> LiveChannel:
    return server.add_channel(topic, message_encoding="json", schema_name=str(schema["title"]),
                              schema_encoding="jsonschema", schema=json.dumps(schema).encode())


def _cdr_channel(server: LiveServer) -> LiveChannel:
    return server.add_channel("/raw", message_encoding="cdr", schema_name="std_msgs/msg/String",
                              schema_encoding="ros2msg", schema=b"string data")


def _collect(client: LiveClient, n: int, timeout: float = 5.0) -> list[tuple[str, int, bytes]]:
    out = []
    for topic, log_time, payload in client.messages(timeout=timeout):
        out.append((topic, log_time, bytes(payload)))
        if len(out) == n:
            break
    return out


def _fast(url: str, topics: list[str] | None = None) -> LiveClient:
    return LiveClient(url, topics, min_backoff=0.02, max_backoff=0.2)


def test_bound_port_and_advertised_channels(server: LiveServer) -> None:
    assert server.port > 0 and server.url == f"ws://127.0.0.1:{server.port}"
    _json_channel(server, "/points", POINT_SCHEMA)
    _json_channel(server, "/labels", LABEL_SCHEMA)
    _cdr_channel(server)
    with _fast(server.url) as client:
        assert client.wait_for_topics(["/points", "/labels", "/raw"], 5)
        assert client.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
        by_topic = {c.topic: c for c in client.channels().values()}
        assert set(by_topic) == {"/points", "/labels", "/raw"}
        points = by_topic["/points"]
        assert (points.encoding, points.schema_name, points.schema_encoding) == (
            "json", "Point", "jsonschema")
        assert json.loads(points.schema) == POINT_SCHEMA
        assert json.loads(by_topic["/labels"].schema) == LABEL_SCHEMA
        raw = by_topic["/raw"]
        assert (raw.encoding, raw.schema_name, raw.schema) == ("cdr", "std_msgs/msg/String",
                                                              b"string data")
        assert server.wait_for_subscribers(1, 5, topics=["/points", "/labels", "/raw"])
        assert server.subscribed_clients() == 1


def test_messages_arrive_in_time_order_with_their_times_and_bytes(server: LiveServer) -> None:
    points = _json_channel(server, "/points", POINT_SCHEMA)
    raw = _cdr_channel(server)
    big = server.add_channel("/big", message_encoding="cdr", schema_name="std_msgs/msg/String",
                             schema_encoding="ros2msg", schema=b"string data")
    with _fast(server.url, ["/points", "/raw", "/big"]) as client:
        assert client.wait_for_topics(["/points", "/raw", "/big"], 5)
        assert server.wait_for_subscribers(1, 5, topics=["/points", "/raw", "/big"])
        assert points.subscribers == raw.subscribers == 1
        sent = []
        t0 = 1_700_000_000_000_000_000
        for i in range(50):
            log_time = t0 + i * 10_000_000
            if i % 2:
                data = json.dumps({"x": i, "y": -i}).encode()
                points.publish(log_time, data)
                sent.append(("/points", log_time, data))
            else:
                data = b"\x00\x01\x00\x00" + os.urandom(8 + i)  # CDR header + arbitrary bytes
                raw.publish(log_time, memoryview(data))
                sent.append(("/raw", log_time, data))
        blob = os.urandom(3 << 20)  # bigger than websockets' default 1 MiB frame limit
        big.publish(t0 + 10**9, blob)
        sent.append(("/big", t0 + 10**9, blob))
        got = _collect(client, len(sent))
    assert got == sent
    assert [t for _, t, _ in got] == sorted(t for _, t, _ in got)


def _publisher(channel: LiveChannel, stop: threading.Event, period: float = 0.002) -> None:
    i = 0
    while not stop.is_set():
        channel.publish(i, json.dumps({"x": i, "y": 0}).encode())
        i += 1
        time.sleep(period)


def test_a_client_that_reconnects_gets_later_messages_and_the_server_survives_drops(
        server: LiveServer) -> None:
    points = _json_channel(server, "/points", POINT_SCHEMA)
    stop = threading.Event()
    errors: list[BaseException] = []

    def run() -> None:
        try:
            _publisher(points, stop)
        except BaseException as error:  # noqa: BLE001 - reported by the assertion below
            errors.append(error)

    thread = threading.Thread(target=run)
    thread.start()
    try:
        with _fast(server.url, ["/points"]) as first:
            seen = _collect(first, 20)
        assert len(seen) == 20
        last = seen[-1][1]
        # a client that vanishes without a close handshake, and one that never reads
        for _ in range(3):
            sock = _raw_handshake(server.port)
            time.sleep(0.05)
            sock.close()
        stalled = _raw_handshake(server.port)
        stalled.sendall(_masked_text(json.dumps(
            {"op": "subscribe", "subscriptions": [{"id": 1, "channelId": points.id}]})))
        with _fast(server.url, ["/points"]) as again:
            later = _collect(again, 20)
        stalled.close()
        assert len(later) == 20 and later[0][1] > last
        assert [t for _, t, _ in later] == sorted(t for _, t, _ in later)
        with _fast(server.url, ["/points"]) as third:  # still serving
            assert len(_collect(third, 5)) == 5
    finally:
        stop.set()
        thread.join(10)
    assert not thread.is_alive() and not errors


def test_the_client_reconnects_when_the_server_goes_away_and_comes_back() -> None:
    with LiveServer("127.0.0.1", 0) as first:
        port = first.port
        a = _json_channel(first, "/points", POINT_SCHEMA)
        client = _fast(first.url, ["/points"])
        assert client.wait_for_topics(["/points"], 5) and first.wait_for_subscribers(1, 5)
        a.publish(1, b'{"x": 1, "y": 1}')
        assert _collect(client, 1) == [("/points", 1, b'{"x": 1, "y": 1}')]
    try:
        deadline = time.monotonic() + 5
        while client.connected and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not client.connected and not client.closed
        time.sleep(0.3)  # a few failed attempts while nothing listens
        with LiveServer("127.0.0.1", port) as second:
            b = _json_channel(second, "/points", POINT_SCHEMA)
            assert second.wait_for_subscribers(1, 5)
            assert client.connections == 2
            b.publish(2, b'{"x": 2, "y": 2}')
            assert _collect(client, 1) == [("/points", 2, b'{"x": 2, "y": 2}')]
    finally:
        client.close()
    assert client.closed and not client.connected


def test_a_topic_advertised_later_is_subscribed_when_it_appears(server: LiveServer) -> None:
    with _fast(server.url, ["/late"]) as client:
        assert client.wait_connected(5)
        assert client.subscribed() == []
        late = _json_channel(server, "/late", POINT_SCHEMA)
        assert client.wait_for_topics(["/late"], 5) and server.wait_for_subscribers(1, 5)
        late.publish(5, b'{"x": 0, "y": 0}')
        assert _collect(client, 1) == [("/late", 5, b'{"x": 0, "y": 0}')]


def test_close_ends_the_message_iterator(server: LiveServer) -> None:
    _json_channel(server, "/points", POINT_SCHEMA)
    client = _fast(server.url)
    assert client.wait_for_topics(["/points"], 5)
    timer = threading.Timer(0.3, client.close)
    timer.start()
    t = time.monotonic()
    assert list(client.messages()) == []
    assert time.monotonic() - t < 5
    timer.join()


def test_an_unreachable_server_is_retried_not_raised() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nothing listens once closed
    with _fast(f"ws://127.0.0.1:{port}") as client:
        assert not client.wait_connected(0.5)
        assert client.last_error and not client.closed


# ---------------------------------------------------------------------------------- raw clients
def _raw_handshake(port: int) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port), timeout=5)
    sock.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                  "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                  "Sec-WebSocket-Version: 13\r\n"
                  "Sec-WebSocket-Protocol: foxglove.sdk.v1, foxglove.websocket.v1\r\n\r\n"
                  ).encode())
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = sock.recv(4096)
        assert chunk, "server closed during the handshake"
        head += chunk
    assert b" 101 " in head.split(b"\r\n", 1)[0]
    return sock


def _masked_text(text: str) -> bytes:
    payload = text.encode()
    assert len(payload) < 126
    mask = b"\x01\x02\x03\x04"
    return bytes([0x81, 0x80 | len(payload)]) + mask + bytes(
        b ^ mask[i % 4] for i, b in enumerate(payload))


def test_a_bad_url_stops_the_client_instead_of_retrying() -> None:
    client = LiveClient("http://127.0.0.1:1/not-a-websocket")
    client._thread.join(5)
    assert client.closed and "InvalidURI" in client.last_error
    assert list(client.messages()) == []


def test_the_url_of_a_server_on_ipv6_puts_the_address_in_brackets() -> None:
    if not socket.has_ipv6:
        pytest.skip("this machine has no IPv6")
    try:
        server = LiveServer("::1", 0)
    except Exception as error:  # noqa: BLE001 - no ::1 on this host (IPv6 disabled)
        pytest.skip(f"cannot listen on ::1 here ({error})")
    with server:
        assert server.url == f"ws://[::1]:{server.port}"
        client = LiveClient(server.url)  # what the printed URL is for
        client.close()
