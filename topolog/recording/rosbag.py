"""ROS 1 bags and rosbag2 (folder with metadata.yaml, bare ``.db3``) through ``rosbags``.

Messages are handed on still serialized (ROS 1 or CDR): topolog parses images itself
(:mod:`topolog.recording.wire`) and only uses rosbags' deserializer for :meth:`decoder`.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import re
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import Any

from topolog.errors import DecodeError, RecordingError
from topolog.recording.source import TopicMeta
from topolog.recording.stats import ReadStats

log = logging.getLogger(__name__)


def error_line(error: BaseException) -> str:
    """Return one line of a rosbags error, which may span lines.

    ``Could not parse:`` and then the whole message definition: the first line is kept, with the
    first line of what it introduces.
    """
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    text = lines[0] if lines else type(error).__name__
    if text.endswith(":") and len(lines) > 1:
        what = lines[1].strip("'\"").split("\\n")[0]  # a repr'd definition: its first line
        text = f"{text} {what[:80]}"
    return text


def _reader_error(path: Path, error: Exception) -> RecordingError:
    """Return the one-line error for a bag rosbags cannot open, and how else to read it."""
    text = re.sub(r"\('(.*)',\)", r"\1", error_line(error))  # rosbags shows its args' tuple
    if "index looks damaged" in text or "Header could not be read" in text:
        text += " (a bag cut short loses its index, which is at its end: `rosbag reindex` " \
                "rebuilds it)"
    mcaps = sorted(path.glob("*.mcap")) if path.is_dir() else []
    if mcaps:  # a rosbag2 bag stored as MCAP: topolog reads the file itself
        text += f" (its MCAP file reads on its own: topolog annotate {mcaps[0]} --output OUT.mcap)"
    return RecordingError(f"cannot read this bag: {text}", path)


def _named_for_rosbags(path: Path, is_ros1: bool) -> Path:
    """Name ``path`` as rosbags must see it.

    Rosbags chooses ROS 1 or rosbag2 (and a rosbag2 file's storage) by the suffix. A file whose
    suffix disagrees with its content gets a path object that reports the right suffix and opens
    the same file.
    """
    if path.is_dir():  # a rosbag2 folder: rosbags takes one named *.bag for a ROS 1 file
        return path if path.suffix != ".bag" else _with_suffix_of("")(path)
    want = ".bag" if is_ros1 else ".db3"
    if path.suffix == want:
        return path
    return _with_suffix_of(want)(path)


def _with_suffix_of(suffix: str) -> type[Path]:
    base: type[Path] = type(Path())

    class _Named(base):  # type: ignore[valid-type,misc]
        @property
        def suffix(self) -> str:  # noqa: D102 - only what rosbags reads
            return suffix

    return _Named


class RosbagSource:
    """:class:`~topolog.recording.source.Source` over a ROS 1 bag or a rosbag2 bag."""

    def __init__(self, path: Path, stats: ReadStats) -> None:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        from topolog.recording import detect_format

        self.path = path
        self.stats = stats
        # By content, never by name: rosbags picks its reader from the suffix, so a ROS 1 bag named
        # .mcap (or a bare rosbag2 .db3 named .bag) is handed to it under the suffix it needs.
        fmt = detect_format(path)
        if fmt == "mcap":
            raise RecordingError("is an MCAP file, not a ROS bag", path)
        is_ros1 = fmt == "ros1bag"
        self.format = fmt
        # rosbag2 bags written before message definitions were stored need a default type store
        store = None if is_ros1 else get_typestore(Stores.ROS2_HUMBLE)
        named = _named_for_rosbags(path, is_ros1)
        self.untyped: dict[str, str] = {}
        try:
            self.reader: Any = AnyReader([named], default_typestore=store)
            self.reader.open()
        except Exception as error:  # noqa: BLE001 - rosbags raises many types for bad input
            self.reader = self._without_failing_types(named, store, error)
        enc = "ros1" if is_ros1 else "cdr"
        self._conns: dict[str, list[Any]] = {}
        self._meta: dict[str, TopicMeta] = {}
        for conn in self.reader.connections:
            self._conns.setdefault(conn.topic, []).append(conn)
            ext_enc = getattr(conn.ext, "serialization_format", enc) or enc
            self._meta.setdefault(conn.topic, TopicMeta(conn.topic, conn.msgtype, ext_enc))

    def _without_failing_types(self, named: Path, store: Any, error: Exception) -> Any:
        """Open the bag leaving out the types that failed (see :mod:`.rosbag_types`).

        Raises
        ------
        RecordingError
            ``error``'s, when the bag does not open that way either, or no type failed (the
            bag itself is damaged).
        """
        from topolog.recording.rosbag_types import TolerantAnyReader

        try:
            reader = TolerantAnyReader([named], default_typestore=store)
            reader.open()
        except Exception:  # noqa: BLE001 - as above: the first error says what is wrong
            raise _reader_error(self.path, error) from None
        if not reader.untyped:
            reader.close()
            raise _reader_error(self.path, error) from None
        self.untyped = dict(reader.untyped)
        for msgtype, why in sorted(self.untyped.items()):
            topics = sorted({c.topic for c in reader.connections if c.msgtype == msgtype})
            log.warning("%s: %s (%s): %s; read as bytes only (images are parsed by topolog "
                        "itself)", self.path, ", ".join(topics), msgtype, why)
        return reader

    def topics(self) -> dict[str, TopicMeta]:
        """Return every topic of the bag, with its :class:`TopicMeta`."""
        return dict(self._meta)

    def times(self, topic: str) -> tuple[int, int, int]:
        """Return ``(message count, first log time, last log time)`` of a topic.

        The times are -1 when the topic has no message.
        """
        conns = self._conns.get(topic, [])
        count = sum(c.msgcount for c in conns)
        first = last = -1
        for conn in conns:
            index = getattr(conn.owner, "indexes", None)  # ROS 1: per-connection time index
            if isinstance(index, dict) and conn.id in index:
                stamps = [entry.time for entry in index[conn.id]]
            else:
                stamps = [t for _, t, _ in self._messages([conn])]
            if stamps:
                first = min(stamps) if first < 0 else min(first, min(stamps))
                last = max(last, max(stamps))
        return count, first, last

    def iter_raw(self, topics: Collection[str], start: int | None,
                 end: int | None) -> Iterator[tuple[str, int, memoryview | None]]:
        """Yield ``(topic, log_time, serialized message)`` in log-time order.

        Only messages with ``start <= log_time <= end`` are yielded (either bound None: open).
        """
        conns = [c for t in topics for c in self._conns.get(t, [])]
        if not conns:
            return
        stop = None if end is None else end + 1  # rosbags' stop is exclusive
        for conn, timestamp, raw in self._messages(conns, start, stop):
            yield conn.topic, timestamp, memoryview(raw)

    def iter_connections(self) -> Iterator[tuple[Any, int, bytes]]:
        """Every message ``(rosbags connection, log_time, raw bytes)`` in log-time order."""
        yield from self._messages([])

    def _messages(self, conns: list[Any], start: int | None = None,
                  stop: int | None = None) -> Iterator[tuple[Any, int, bytes]]:
        """Yield rosbags' messages of ``conns`` (every one when empty) in ``[start, stop)``.

        A damaged chunk of a ROS 1 bag (it does not decompress, or its records do not parse) is
        skipped, counted in ``stats.corrupt_chunks`` and said, and reading goes on after it; any
        other damage ends the stream with a warning and ``stats.truncated``.
        """
        while True:
            yielded = 0
            try:
                for item in self.reader.messages(connections=conns, start=start, stop=stop):
                    yielded += 1
                    yield item
                return
            except Exception as error:  # noqa: BLE001 - rosbags raises many types on damage
                reason = str(error).splitlines()[0] if str(error) else type(error).__name__
                skip = self._damaged_chunk(conns, start, stop, yielded)
                if skip is None:
                    self.stats.truncated = True
                    log.warning("%s: stopped reading at a damaged part of the bag (%s)",
                                self.path, reason)
                    return
                position, start, lost = skip
                if position not in self.stats.corrupt_chunks:
                    self.stats.corrupt_chunks.append(position)
                    log.warning("%s: skipped the damaged chunk at byte %d (%s): %d message(s) "
                                "of it left out", self.path, position, reason, lost)

    def _damaged_chunk(self, conns: list[Any], start: int | None, stop: int | None,
                       yielded: int) -> tuple[int, int, int] | None:
        """Find the ROS 1 chunk a read failed in, from the bag's index; None if not a ROS 1 bag.

        rosbags reads a ROS 1 bag's messages in the order of its index (each entry: time, chunk,
        offset): the read that failed is the entry after the ``yielded`` ones in the same order.

        Returns
        -------
        tuple of int or None
            The chunk's byte position, the time to read on from (past the chunk's last
            message), and how many of the wanted messages that skips.
        """
        bags: list[Any] = list(getattr(self.reader, "readers", ()))
        if self.format != "ros1bag" or len(bags) != 1:
            return None
        bag = bags[0]
        indexes, infos = getattr(bag, "indexes", None), getattr(bag, "chunk_infos", None)
        if not isinstance(indexes, dict) or not infos:
            return None
        wanted = conns or list(bag.connections)
        entries = (e for e in heapq.merge(*(indexes.get(c.id, []) for c in wanted))
                   if (start is None or e.time >= start) and (stop is None or e.time < stop))
        failed = next(itertools.islice(entries, yielded, None), None)
        end = next((i.end_time for i in infos if failed is not None and i.pos == failed.chunk_pos),
                   None)
        if failed is None or end is None:
            return None
        end = max(end, failed.time)  # (an index whose chunk ends before its entry: still on)
        lost = 1 + sum(1 for _ in itertools.takewhile(lambda e: e.time <= end, entries))
        return failed.chunk_pos, end + 1, lost

    def __enter__(self) -> RosbagSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def decoder(self, topic: str) -> Callable[[memoryview], object]:
        """Return a function turning one serialized message of ``topic`` into a Python object."""
        msgtype = self._meta[topic].message_type
        if msgtype in self.untyped:
            raise DecodeError(f"{self.path}: {topic}: cannot decode {msgtype}: "
                              f"{self.untyped[msgtype]}")
        reader = self.reader
        return lambda data: reader.deserialize(bytes(data), msgtype)

    def connections(self) -> list[Any]:
        """Rosbags ``Connection`` objects (for conversion)."""
        return list(self.reader.connections)

    def close(self) -> None:
        """Close the bag."""
        self.reader.close()
