"""What a reader saw while reading: counts of messages, decoded and skipped frames, damage."""

from __future__ import annotations

from array import array
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import overload


@dataclass
class ReadStats:
    """Counters of one :class:`~topolog.recording.Recording` (mutable: updated while reading).

    Attributes
    ----------
    messages_read : int
        Messages taken out of the file (all topics read, including depth and camera info).
    frames_decoded : int
        Image frames decoded and yielded.
    frames_skipped : int
        Image or depth messages that could not be decoded (corrupt data, absurd header); each is
        skipped, logged and counted, never fatal.
    frames_out_of_time : int
        Of ``frames_skipped``, the image messages whose log time is before 1970 or past 2262
        (int64 ns): well-formed, but no frame or annotation of topolog's can stand at it.
    depth_unmatched : int
        Frames yielded with ``depth=None`` because no depth message was within the tolerance.
    corrupt_chunks : list of int
        File offsets of chunks skipped because their CRC or decompression failed.
    truncated : bool
        True when the file ends before its summary (read up to the last complete record).
    skipped_frames : SkippedFrames
        Every image frame :meth:`~topolog.recording.Recording.frames` could not yield, in stream
        order (so that a writer can still give it an empty overlay at its own stamp): a sequence
        of :class:`SkippedFrame` kept as 28 bytes a frame.
    """

    messages_read: int = 0
    frames_decoded: int = 0
    frames_skipped: int = 0
    frames_out_of_time: int = 0
    depth_unmatched: int = 0
    corrupt_chunks: list[int] = field(default_factory=list)
    truncated: bool = False
    skipped_frames: SkippedFrames = field(default_factory=lambda: SkippedFrames())


@dataclass(frozen=True)
class SkippedFrame:
    """An image message that was read but not yielded as a frame.

    Attributes
    ----------
    topic : str
    index : int
        Its position among the topic's messages (the gap it leaves in ``Frame.index``).
    log_time : int
    stamp : int
        Header stamp when the message could be parsed and has one, else ``log_time`` (the key
        frames are paired and matched by, as for a decoded frame).
    """

    topic: str
    index: int
    log_time: int
    stamp: int


class SkippedFrames(Sequence[SkippedFrame]):
    """A list of :class:`SkippedFrame` stored as numbers: 28 bytes a frame, not ~200.

    A log whose every frame is corrupt skips as many frames as it has; the records are kept as
    three ``array('q')`` (index, log time, stamp) and an ``array('I')`` of topic numbers, and
    made again as :class:`SkippedFrame` when read. Equal to a list of the same records.
    """

    def __init__(self, frames: Iterable[SkippedFrame] = ()) -> None:
        self._topics: list[str] = []
        self._topic_ids: dict[str, int] = {}
        self._topic = array("I")
        self._index = array("q")
        self._log_time = array("q")
        self._stamp = array("q")
        for frame in frames:
            self.append(frame)

    def append(self, frame: SkippedFrame) -> None:
        """Add one record (after the earlier ones)."""
        topic = self._topic_ids.get(frame.topic)
        if topic is None:
            topic = self._topic_ids[frame.topic] = len(self._topics)
            self._topics.append(frame.topic)
        self._topic.append(topic)
        self._index.append(frame.index)
        self._log_time.append(frame.log_time)
        self._stamp.append(frame.stamp)

    def __len__(self) -> int:
        return len(self._index)

    @overload
    def __getitem__(self, i: int) -> SkippedFrame: ...
    @overload
    def __getitem__(self, i: slice) -> list[SkippedFrame]: ...
    def __getitem__(self, i: int | slice) -> SkippedFrame | list[SkippedFrame]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        return SkippedFrame(
            self._topics[self._topic[i]], self._index[i], self._log_time[i], self._stamp[i]
        )

    def __iter__(self) -> Iterator[SkippedFrame]:
        for k in range(len(self)):
            yield self[k]

    def __eq__(self, other: object) -> bool:
        if isinstance(other, (SkippedFrames, list, tuple)):
            return len(self) == len(other) and all(a == b for a, b in zip(self, other, strict=True))
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"SkippedFrames({list(self)!r})"

    @property
    def nbytes(self) -> int:
        """Bytes of the records' arrays (what grows per skipped frame)."""
        return sum(
            a.itemsize * len(a) for a in (self._topic, self._index, self._log_time, self._stamp)
        )
