"""Which streams of a recording a run processes: one rule for every command."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

from topolog.errors import RecordingError
from topolog.recording.frames import StreamInfo

log = logging.getLogger(__name__)


def same_topic(a: str, b: str) -> bool:
    """True when two topic names are the same topic (a leading ``/`` is optional in either)."""
    return a.strip("/") == b.strip("/")


def select_cameras(
    streams: Sequence[StreamInfo], cameras: Sequence[str], path: str | Path
) -> list[StreamInfo]:
    """The camera streams a run processes.

    Parameters
    ----------
    streams : sequence of StreamInfo
        Every stream of the recording (``Recording.streams()``).
    cameras : sequence of str
        Image topics asked for (a leading ``/`` is optional); empty for every supported one.
    path : str or Path
        The recording, named in errors.

    Returns
    -------
    list of StreamInfo
        The named streams in the order given, or every supported image stream in log order
        (unsupported ones are skipped with a warning).

    Raises
    ------
    RecordingError
        A named stream that does not exist or cannot be decoded, or no stream left.
    """
    images = [s for s in streams if not s.is_depth]
    if cameras:
        chosen = []
        for name in cameras:
            match = next((s for s in images if same_topic(s.topic, name)), None)
            if match is None:
                known = ", ".join(s.topic for s in images) or "none"
                raise RecordingError(f"has no image stream {name!r}; image streams: {known}", path)
            if not match.supported:
                reason = match.reason or f"unsupported encoding {match.encoding}"
                raise RecordingError(f"{match.topic}: {reason}", path)
            chosen.append(match)
        return chosen
    if not images:
        raise RecordingError("has no image stream to annotate (see `topolog info`)", path)
    for s in images:
        if not s.supported:
            log.warning("%s: skipping %s: %s", path, s.topic, s.reason or s.encoding)
    chosen = [s for s in images if s.supported]
    if not chosen:
        raise RecordingError("has no image stream topolog can decode", path)
    return chosen
