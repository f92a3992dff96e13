"""The Foxglove WebSocket protocol v1, as far as a subscriber needs it: no I/O, no dependency.

Spec: ``docs/spec.md`` of github.com/foxglove/ws-protocol ("Foxglove WebSocket protocol v1").

* Subprotocol: the spec names ``foxglove.websocket.v1``; servers built on the Foxglove SDK
  (foxglove-sdk 0.30 as tested here, foxglove_bridge 3.x) accept only ``foxglove.sdk.v1`` and
  answer HTTP 400 ("Missing expected sec-websocket-protocol header") to any other offer. The
  two name the same protocol, so a client offers both (:data:`SUBPROTOCOLS`).
  ``foxglove.sdk.v1.1`` is *not* offered: it changes ``advertise`` (schemas sent once per
  connection, in a table).
* Text messages are JSON objects with an ``op`` (spec, "JSON messages"). The server sends
  ``serverInfo`` first, then at least one ``advertise``.
* ``advertise.channels[]``: ``id``, ``topic``, ``encoding``, ``schemaName``, ``schema`` (a string)
  and an optional ``schemaEncoding``. A text schema (``jsonschema``, ``ros2msg``, ``ros1msg``,
  ``ros2idl``, ``omgidl``) is the text itself; a binary one (``protobuf`` FileDescriptorSet,
  ``flatbuffer`` .bfbs) is base64 (Foxglove docs, "Custom schema encodings": "For Foxglove
  WebSocket connections, the schema must also be base64-encoded, as it is represented as a
  string"). When ``schemaEncoding`` is missing it follows from the message encoding.
* ``subscribe`` carries client-chosen subscription ids, unique among active subscriptions;
  ``unsubscribe`` lists them.
* Binary messages start with a one-byte opcode, integers little-endian (spec, "Binary messages").
  Message Data is ``0x01``, subscription id ``uint32``, log (receive) time ``uint64`` ns, payload;
  Time is ``0x02``, ``uint64`` ns.
"""

from __future__ import annotations

import base64
import binascii
import json
import struct
from dataclasses import dataclass
from typing import Any

#: Offered in this order; an SDK server picks ``foxglove.sdk.v1``, an older one the spec's name.
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")

OP_MESSAGE_DATA = 0x01
OP_TIME = 0x02
_MESSAGE_HEAD = struct.Struct("<BIQ")
_TIME = struct.Struct("<BQ")

#: Schema encodings whose schema travels base64-encoded in ``advertise``.
BINARY_SCHEMA_ENCODINGS = frozenset({"protobuf", "flatbuffer"})
#: The schema encoding a message encoding implies when ``schemaEncoding`` is missing.
DEFAULT_SCHEMA_ENCODING = {"json": "jsonschema", "protobuf": "protobuf", "flatbuffer": "flatbuffer",
                           "ros1": "ros1msg", "cdr": "ros2msg"}


class ProtocolError(ValueError):
    """A server message that does not follow the protocol (the client logs it and goes on)."""


@dataclass(frozen=True)
class ChannelInfo:
    """One channel a server advertised.

    Attributes
    ----------
    id : int
        The server's channel id (valid for one connection).
    topic : str
    encoding : str
        Message encoding: ``cdr``, ``ros1``, ``json``, ``protobuf``, ...
    schema_name : str
        e.g. ``sensor_msgs/msg/CompressedImage``.
    schema_encoding : str
        ``ros2msg``, ``jsonschema``, ``protobuf``, ... (deduced when the server omitted it).
    schema : bytes
        The schema itself: text as UTF-8, binary schemas base64-decoded.
    """

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    schema: bytes


def parse_channel(obj: Any) -> ChannelInfo:
    """Read one entry of ``advertise.channels``.

    Raises
    ------
    ProtocolError
        A field is missing or of the wrong type, or a binary schema is not base64.
    """
    if not isinstance(obj, dict):
        raise ProtocolError(f"advertised channel is not an object: {obj!r:.80}")
    try:
        cid, topic, encoding = obj["id"], obj["topic"], obj["encoding"]
        schema_name = obj.get("schemaName", "")
        schema_text = obj.get("schema", "")
    except KeyError as error:
        raise ProtocolError(f"advertised channel without {error}") from None
    schema_encoding = obj.get("schemaEncoding") or DEFAULT_SCHEMA_ENCODING.get(encoding, "")
    if (not isinstance(cid, int) or isinstance(cid, bool) or not isinstance(topic, str)
            or not isinstance(encoding, str) or not isinstance(schema_name, str)
            or not isinstance(schema_text, str) or not isinstance(schema_encoding, str)):
        raise ProtocolError(f"advertised channel with a field of the wrong type: {obj!r:.200}")
    if schema_encoding in BINARY_SCHEMA_ENCODINGS:
        try:
            schema = base64.b64decode(schema_text, validate=True)
        except (binascii.Error, ValueError) as error:
            raise ProtocolError(f"{topic}: {schema_encoding} schema is not base64 ({error})"
                                ) from None
    else:
        schema = schema_text.encode()
    return ChannelInfo(cid, topic, encoding, schema_name, schema_encoding, schema)


def parse_text(text: str | bytes) -> dict[str, Any]:
    """Decode a text message into its JSON object (with an ``op``).

    Raises
    ------
    ProtocolError
        Not JSON, not an object, or no string ``op``.
    """
    try:
        obj = json.loads(text)
    except (ValueError, UnicodeDecodeError) as error:
        raise ProtocolError(f"text message is not JSON ({error})") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("op"), str):
        raise ProtocolError(f"text message without an op: {str(text)[:80]!r}")
    return obj


def parse_message_data(data: bytes | bytearray | memoryview) -> tuple[int, int, memoryview]:
    """Split a binary Message Data message into ``(subscription id, log time ns, payload)``.

    The payload is a zero-copy slice of ``data``.

    Raises
    ------
    ProtocolError
        Shorter than its 13-byte head, or another opcode.
    """
    view = memoryview(data)
    if len(view) < _MESSAGE_HEAD.size or view[0] != OP_MESSAGE_DATA:
        raise ProtocolError(f"not a message-data frame ({len(view)} bytes)")
    _, sub_id, log_time = _MESSAGE_HEAD.unpack_from(view)
    return sub_id, log_time, view[_MESSAGE_HEAD.size:]


def parse_time(data: bytes | bytearray | memoryview) -> int:
    """Read the timestamp (ns) of a binary Time message.

    Raises
    ------
    ProtocolError
        Shorter than 9 bytes, or another opcode.
    """
    if len(data) < _TIME.size or data[0] != OP_TIME:
        raise ProtocolError(f"not a time frame ({len(data)} bytes)")
    return int(_TIME.unpack_from(data)[1])


def subscribe(pairs: list[tuple[int, int]]) -> str:
    """Build a ``subscribe`` message from ``(subscription id, channel id)`` pairs."""
    return json.dumps({"op": "subscribe",
                       "subscriptions": [{"id": s, "channelId": c} for s, c in pairs]})


def unsubscribe(subscription_ids: list[int]) -> str:
    """Build an ``unsubscribe`` message."""
    return json.dumps({"op": "unsubscribe", "subscriptionIds": list(subscription_ids)})


def message_data(subscription_id: int, log_time: int, payload: bytes) -> bytes:
    """Build a binary Message Data message (what a server sends; for tests and stand-ins)."""
    return _MESSAGE_HEAD.pack(OP_MESSAGE_DATA, subscription_id, log_time) + payload
