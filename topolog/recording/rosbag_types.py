"""A bag whose message types do not all parse: read it with the types that do.

rosbags' ``AnyReader`` builds one type store from every connection's message definition and
checks each type's digest, and one connection that fails (a definition it cannot parse, an
``md5sum`` of ``*`` from ``topic_tools``' relays, a digest that disagrees) makes the whole bag
unreadable, although topolog parses images itself (:mod:`topolog.recording.wire`) and needs the
type store only for the few topics it decodes generically (poses). :class:`TolerantAnyReader`
is ``AnyReader`` with each connection's types taken on their own: the ones that fail are left
out and named (:attr:`TolerantAnyReader.untyped`), and only their topics cannot be decoded.
It is the fallback, used only when ``AnyReader`` itself refuses a bag.
"""

from __future__ import annotations

from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from topolog.recording.rosbag import error_line

#: how rosbag2 separates the IDL definitions of a type and its dependencies
_IDL_SEPARATOR = "=" * 80 + "\n"


def _types_of(connection: Any) -> dict[str, Any]:
    """Return the types a connection's message definition declares (as ``AnyReader`` reads it)."""
    data = connection.msgdef.data
    if connection.msgdef.format == MessageDefinitionFormat.MSG:
        return dict(get_types_from_msg(data, connection.msgtype))
    if data.startswith(f"{_IDL_SEPARATOR}IDL: "):
        types: dict[str, Any] = {}
        for part in data.split(_IDL_SEPARATOR)[1:]:
            types.update(get_types_from_idl(part.split("\n", 1)[1]))
        return types
    return dict(get_types_from_idl(data))


class TolerantAnyReader(AnyReader):  # type: ignore[misc]
    """``AnyReader`` that leaves out the types of the connections whose types fail.

    Attributes
    ----------
    untyped : dict of str to str
        Message type -> why it cannot be decoded (its definition does not parse, or its digest
        disagrees with it).
    """

    untyped: dict[str, str]

    def _open(self) -> None:
        assert self.stack
        for reader in self.readers:
            self.stack.enter_context(reader)
        self.untyped = {}
        connections = [c for reader in self.readers for c in reader.connections]
        defined = [c for c in connections if c.msgdef.format != MessageDefinitionFormat.NONE]
        types: dict[str, Any] = {}
        digests: dict[str, str] = {}
        for connection in defined:
            try:
                types.update(_types_of(connection))
            except Exception as error:  # noqa: BLE001 - the type system raises many kinds
                why = error_line(error)
                self.untyped[connection.msgtype] = f"its definition does not parse ({why})"
                continue
            if connection.digest:
                digests[connection.msgtype] = connection.digest
        if not defined and self.default_typestore is not None:
            types.update(self.default_typestore.fielddefs)
        typestore = get_typestore(Stores.EMPTY)
        typestore.register(types)
        digest_of = (typestore.hash_rihs01 if self.is2
                     else lambda name: typestore.generate_msgdef(name)[1])
        for msgtype, digest in digests.items():
            try:
                have = digest_of(msgtype)
            except Exception as error:  # noqa: BLE001 - a dependency left out above
                self.untyped[msgtype] = f"its definition is incomplete ({error_line(error)})"
                continue
            if have != digest:
                self.untyped[msgtype] = f"its digest {digest} disagrees with its definition"
        self.connections = connections
        self.typestore = typestore
