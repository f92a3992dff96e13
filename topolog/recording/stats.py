"""What a reader saw while reading: counts of messages, decoded and skipped frames, damage."""

from __future__ import annotations

from dataclasses import dataclass, field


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
    depth_unmatched : int
        Frames yielded with ``depth=None`` because no depth message was within the tolerance.
    corrupt_chunks : list of int
        File offsets of chunks skipped because their CRC or decompression failed.
    truncated : bool
        True when the file ends before its summary (read up to the last complete record).
    skipped_frames : list of SkippedFrame
        Every image frame :meth:`~topolog.recording.Recording.frames` could not yield, in stream
        order (so that a writer can still give it an empty overlay at its own stamp).
    """

    messages_read: int = 0
    frames_decoded: int = 0
    frames_skipped: int = 0
    depth_unmatched: int = 0
    corrupt_chunks: list[int] = field(default_factory=list)
    truncated: bool = False
    skipped_frames: list[SkippedFrame] = field(default_factory=list)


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
