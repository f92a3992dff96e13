"""The protocol codec (no server, no extra needed): advertise entries, binary frames, requests."""

from __future__ import annotations

import base64
import json

import pytest

from topolog.live import protocol
from topolog.live.protocol import ProtocolError


def test_text_schemas_are_kept_and_binary_ones_base64_decoded() -> None:
    ros = protocol.parse_channel({"id": 3, "topic": "/c", "encoding": "cdr",
                                  "schemaName": "std_msgs/msg/String", "schema": "string data"})
    assert (ros.id, ros.topic, ros.encoding, ros.schema_name) == (3, "/c", "cdr",
                                                                 "std_msgs/msg/String")
    assert ros.schema_encoding == "ros2msg"  # deduced from the message encoding
    assert ros.schema == b"string data"
    pb = protocol.parse_channel({"id": 4, "topic": "/p", "encoding": "protobuf",
                                 "schemaName": "foxglove.CompressedImage",
                                 "schemaEncoding": "protobuf",
                                 "schema": base64.b64encode(b"\x00\x01\xff").decode()})
    assert pb.schema == b"\x00\x01\xff"
    js = protocol.parse_channel({"id": 5, "topic": "/j", "encoding": "json", "schemaName": "J",
                                 "schemaEncoding": "jsonschema", "schema": '{"type":"object"}'})
    assert json.loads(js.schema) == {"type": "object"}


@pytest.mark.parametrize("entry", [
    {"topic": "/a", "encoding": "json"},                                   # no id
    {"id": "1", "topic": "/a", "encoding": "json"},                        # id not a number
    {"id": 1, "topic": "/a", "encoding": "protobuf", "schema": "not base64!"},
    [1, 2],
])
def test_bad_advertise_entries_raise_protocol_error(entry: object) -> None:
    with pytest.raises(ProtocolError):
        protocol.parse_channel(entry)


def test_message_data_round_trips_with_little_endian_fields() -> None:
    frame = protocol.message_data(7, 2**63 + 5, b"payload")
    assert frame[:1] == b"\x01" and frame[1:5] == (7).to_bytes(4, "little")
    assert frame[5:13] == (2**63 + 5).to_bytes(8, "little")
    sub, log_time, payload = protocol.parse_message_data(frame)
    assert (sub, log_time, bytes(payload)) == (7, 2**63 + 5, b"payload")
    with pytest.raises(ProtocolError):
        protocol.parse_message_data(frame[:12])
    with pytest.raises(ProtocolError):
        protocol.parse_message_data(b"\x02" + frame[1:])
    assert protocol.parse_time(b"\x02" + (42).to_bytes(8, "little")) == 42


def test_requests_are_the_spec_json() -> None:
    assert json.loads(protocol.subscribe([(0, 3), (1, 5)])) == {
        "op": "subscribe", "subscriptions": [{"id": 0, "channelId": 3}, {"id": 1, "channelId": 5}]}
    assert json.loads(protocol.unsubscribe([0, 1])) == {"op": "unsubscribe",
                                                        "subscriptionIds": [0, 1]}
    with pytest.raises(ProtocolError):
        protocol.parse_text("[]")
    with pytest.raises(ProtocolError):
        protocol.parse_text("{")
    assert protocol.parse_text('{"op": "status", "level": 0}')["op"] == "status"


def test_a_missing_extra_names_it(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from topolog.errors import MissingExtraError
    from topolog.live import LiveClient, LiveServer

    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove -> ImportError
    monkeypatch.setitem(sys.modules, "websockets.sync", None)
    with pytest.raises(MissingExtraError, match=r"topolog\[live\]"):
        LiveServer(port=0)
    with pytest.raises(MissingExtraError, match=r"topolog\[live\]"):
        LiveClient("ws://127.0.0.1:1")
