"""Write a chunked, fully indexed copy of an MCAP whose own layout cannot be indexed as it is.

An ``--output`` copy of a log with messages outside chunks (valid MCAP, written with
``use_chunking=False``), chunks without message indexes, or corrupt chunks in the middle cannot be
made by copying a prefix and appending: the new summary would index only topolog's chunks and
every indexed reader would see none of the original messages. Such a copy is rewritten instead:
every readable message, in file order, with its channel, sequence number, times and bytes, goes
into new zstd chunks with message indexes, a summary with statistics, and the original
attachments and metadata (the mcap Writer lays it out, as :mod:`topolog.recording.convert` does for
bags). Schema and channel ids are renumbered in order of appearance. Corrupt chunks are skipped
with a warning naming their offset. The input is only read; an in-place append never does this.
"""

from __future__ import annotations

import io
import logging
import struct
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Header, Metadata, Schema
from mcap.writer import Writer

from topolog.output.mcap_layout import MAGIC, PARSE_ERRORS, McapLayout
from topolog.output.mcap_scan import (
    MAX_CHUNK_RECORD,
    MAX_DEFINITION,
    CorruptChunk,
    parse_chunk,
    record_end,
)

log = logging.getLogger(__name__)

_HEAD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")


class _Copy:
    """Feeds records of the source into a Writer, renumbering schema and channel ids."""

    def __init__(self, writer: Writer, path: str | Path) -> None:
        self.w, self.path = writer, path
        self.schemas: dict[int, Schema] = {}
        self.schema_ids: dict[int, int] = {}
        self.channels: dict[int, Channel] = {}
        self.channel_ids: dict[int, int] = {}
        self.messages = 0
        self.orphans = 0

    def schema(self, s: Schema) -> None:
        self.schemas.setdefault(s.id, s)

    def channel(self, c: Channel) -> None:
        self.channels.setdefault(c.id, c)

    def _schema_id(self, sid: int) -> int:
        if sid == 0 or sid not in self.schemas:
            return 0
        if sid not in self.schema_ids:
            s = self.schemas[sid]
            self.schema_ids[sid] = self.w.register_schema(s.name, s.encoding, s.data)
        return self.schema_ids[sid]

    def _channel_id(self, cid: int) -> int | None:
        if cid not in self.channel_ids:
            c = self.channels.get(cid)
            if c is None:
                return None
            self.channel_ids[cid] = self.w.register_channel(
                c.topic, c.message_encoding, self._schema_id(c.schema_id), dict(c.metadata)
            )
        return self.channel_ids[cid]

    def message(self, body: bytes | memoryview) -> None:
        cid, sequence, log_time, publish_time = _MESSAGE.unpack_from(body, 0)
        new = self._channel_id(cid)
        if new is None:
            self.orphans += 1
            return
        self.w.add_message(new, log_time, bytes(body[_MESSAGE.size :]), publish_time, sequence)
        self.messages += 1

    def records(self, data: bytes) -> None:
        """Feed the records of one decompressed chunk into the writer."""
        pos = 0
        while pos + 9 <= len(data):
            opcode, length = _HEAD.unpack_from(data, pos)
            body = memoryview(data)[pos + 9 : pos + 9 + length]
            if opcode == Opcode.SCHEMA:
                self.schema(Schema.read(ReadDataStream(io.BytesIO(bytes(body)))))
            elif opcode == Opcode.CHANNEL:
                self.channel(Channel.read(ReadDataStream(io.BytesIO(bytes(body)))))
            elif opcode == Opcode.MESSAGE:
                self.message(body)
            pos += 9 + length

    def finish(self) -> None:
        for cid in sorted(self.channels):  # channels without messages are kept too
            self._channel_id(cid)


def rewrite(f: BinaryIO, path: str | Path, layout: McapLayout, out: BinaryIO) -> int:
    """Write every readable record of ``f``'s data section ``[0, layout.data_end)`` into ``out``.

    ``layout`` comes from :func:`topolog.output.mcap_scan.scan_layout`, which checked that every
    record up to ``data_end`` has a length that fits; chunks are checked again here, one at a time
    (memory: one chunk).

    Returns
    -------
    int
        The number of messages written.
    """
    f.seek(len(MAGIC))
    profile, library = "", "topolog rewrite"
    head = f.read(9)
    if len(head) == 9 and head[0] == Opcode.HEADER:
        try:
            header = Header.read(ReadDataStream(io.BytesIO(f.read(_HEAD.unpack(head)[1]))))
            profile, library = header.profile, header.library or library
        except PARSE_ERRORS:
            pass
    writer = Writer(out)
    writer.start(profile=profile, library=library)
    copy = _Copy(writer, path)
    pos = len(MAGIC)
    while pos + 9 <= layout.data_end:
        f.seek(pos)
        opcode, length = _HEAD.unpack(f.read(9))
        end, _ = record_end(f, pos, opcode, length, layout.data_end)
        if end < 0:
            break
        length = end - pos - 9
        f.seek(pos + 9)
        try:
            if opcode == Opcode.CHUNK:
                if length > MAX_CHUNK_RECORD:
                    raise CorruptChunk(f"its record claims {length} bytes")
                f.seek(pos)
                copy.records(parse_chunk(f.read(end - pos), pos).records)
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL) and length <= MAX_DEFINITION:
                stream = ReadDataStream(io.BytesIO(f.read(length)))
                if opcode == Opcode.SCHEMA:
                    copy.schema(Schema.read(stream))
                else:
                    copy.channel(Channel.read(stream))
            elif opcode == Opcode.MESSAGE and length >= _MESSAGE.size:
                copy.message(f.read(length))
            elif opcode == Opcode.ATTACHMENT:
                a = Attachment.read(ReadDataStream(io.BytesIO(f.read(length))))
                writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            elif opcode == Opcode.METADATA and length <= MAX_DEFINITION:
                m = Metadata.read(ReadDataStream(io.BytesIO(f.read(length))))
                writer.add_metadata(m.name, dict(m.metadata))
        except CorruptChunk as error:
            log.warning(
                "%s: skipping the corrupt chunk at offset %d (%s): its messages are left out of "
                "the copy, as Foxglove's reader cannot read them either", path, pos, error,
            )
        except PARSE_ERRORS:
            log.warning("%s: skipping the unreadable record at offset %d", path, pos)
        pos = end
    copy.finish()
    writer.finish()
    if copy.orphans:
        log.warning(
            "%s: %d messages on channels that are never defined are not kept", path, copy.orphans
        )
    return copy.messages
