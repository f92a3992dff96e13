"""The narrow interface between a file format and :class:`~topolog.recording.Recording`.

A *source* lists topics and yields raw serialized messages in log-time order; everything above it
(image parsing, decoding, depth pairing, thread pool) is shared by all formats.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class TopicMeta:
    """A topic of a recording.

    Attributes
    ----------
    topic : str
    message_type : str
        Schema name as stored (``sensor_msgs/msg/Image``, ``sensor_msgs/Image``,
        ``foxglove.RawImage``).
    message_encoding : str
        Serialization: ``cdr``, ``ros1``, ``protobuf`` or ``json``.
    """

    topic: str
    message_type: str
    message_encoding: str


class Source(Protocol):
    """What a format backend provides."""

    format: str

    def topics(self) -> dict[str, TopicMeta]:
        """Every topic of the file."""
        ...

    def times(self, topic: str) -> tuple[int, int, int]:
        """``(message count, first log time, last log time)`` of a topic (times -1 when empty)."""
        ...

    def iter_raw(
        self, topics: Collection[str], start: int | None, end: int | None
    ) -> Iterator[tuple[str, int, memoryview | None]]:
        """Yield ``(topic, log_time, serialized message)`` in log-time order, ``start <= t <= end``.

        The message is None when it is known to be lost (in a corrupt chunk).
        """
        ...

    def decoder(self, topic: str) -> Callable[[memoryview], object]:
        """Return a function turning one serialized message of ``topic`` into a Python object."""
        ...

    def close(self) -> None:
        """Release the file."""
        ...
