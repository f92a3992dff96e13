"""Which streams of a recording a run processes: one rule for every command."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

from topolog.errors import RecordingError
from topolog.recording.frames import StreamInfo

log = logging.getLogger(__name__)


def same_topic(a: str, b: str) -> bool:
    """Tell whether two topic names are the same topic (a leading ``/`` is optional in either).

    Parameters
    ----------
    a, b : str
        The topic names.

    Returns
    -------
    bool
        True when they name the same topic.
    """
    return a.strip("/") == b.strip("/")


def camera_streams(streams: Sequence[StreamInfo]) -> list[StreamInfo]:
    """Select the streams that are cameras.

    These are every image stream, and every depth stream that no image stream pairs with (a ToF
    or depth-only camera, read on its own: see :meth:`Recording.frames`). A depth stream paired
    with an image stream is that camera's depth, not a camera of its own. A stream whose messages
    could not be read is neither (it is unsupported, with the reason: :meth:`Recording.streams`).

    Parameters
    ----------
    streams : sequence of StreamInfo
        Every stream of the recording (``Recording.streams()``).

    Returns
    -------
    list of StreamInfo
        The camera streams, in the order of ``streams``.
    """
    paired = {s.depth_topic for s in streams if not s.is_depth and s.depth_topic}
    return [s for s in streams if not s.is_depth or s.topic not in paired]


def select_cameras(
    streams: Sequence[StreamInfo], cameras: Sequence[str], path: str | Path
) -> list[StreamInfo]:
    """Select the camera streams a run processes.

    Parameters
    ----------
    streams : sequence of StreamInfo
        Every stream of the recording (``Recording.streams()``).
    cameras : sequence of str
        Topics asked for (a leading ``/`` is optional): image streams, or depth streams read on
        their own; empty for every supported camera (:func:`camera_streams`).
    path : str or Path
        The recording, named in errors.

    Returns
    -------
    list of StreamInfo
        The named streams in the order given (a stream named twice, with or without its leading
        ``/``, once), or every supported camera stream in log order (unsupported or unreadable
        ones are skipped with a warning).

    Raises
    ------
    RecordingError
        A named stream that does not exist or cannot be decoded, or no stream left.
    """
    candidates = camera_streams(streams)
    if cameras:
        chosen: list[StreamInfo] = []
        for name in cameras:
            match = next((s for s in candidates if same_topic(s.topic, name)), None)
            if match is None:  # a paired depth stream, named on purpose, is read on its own
                match = next((s for s in streams if same_topic(s.topic, name)), None)
            if match is None:
                known = ", ".join(s.topic for s in candidates) or "none"
                raise RecordingError(f"has no image stream {name!r}; image streams: {known}", path)
            if not match.supported:
                reason = match.reason or f"unsupported encoding {match.encoding}"
                raise RecordingError(f"{match.topic}: {reason}", path)
            if all(c.topic != match.topic for c in chosen):  # its channels are written once
                chosen.append(match)
        return chosen
    if not candidates:
        raise RecordingError("has no image stream to annotate (see `topolog info`)", path)
    for s in candidates:
        if not s.supported:
            log.warning("%s: skipping %s: %s", path, s.topic, s.reason or s.encoding)
    chosen = [s for s in candidates if s.supported]
    if not chosen:
        why = "; ".join(f"{s.topic}: {s.reason or s.encoding}" for s in candidates[:3])
        more = f"; {len(candidates) - 3} more" if len(candidates) > 3 else ""
        raise RecordingError(f"has no image stream topolog can decode ({why}{more})", path)
    return chosen
