"""Where one log's annotations go: in place, into a copy, or into a conversion of a bag.

* An MCAP input is appended to in place (journaled; see :mod:`topolog.output.mcap_append`), or
  copied to ``output`` with the annotations when given.
* A ROS1 bag or a rosbag2 input is never modified: its messages are converted into
  ``<name>.topolog.mcap`` beside it (or ``output``), and the annotations are appended to that file.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

from topolog.errors import OutputError


def default_output(path: Path, fmt: str) -> Path | None:
    """Where annotations of ``path`` go when no ``--output`` is given (None = in place)."""
    if fmt == "mcap":
        return None
    name = path.name[: -len(path.suffix)] if path.is_file() and path.suffix else path.name
    return path.parent / f"{name}.topolog.mcap"


class AnnotationTarget:
    """Context giving ``(sink_input, sink_output)`` for the annotation sink.

    For an MCAP input that is ``(input, output)``. For a bag or rosbag2 input the recording is first
    converted into a temporary MCAP beside the final output; the sink appends to it in place, and it
    is renamed to the final name only once complete, so the final name never holds a half-written
    file.

    Parameters
    ----------
    source : Path
        The input log.
    fmt : str
        Its format (``Recording.format``).
    target : Path or None
        The output file, None to append to an MCAP input in place.
    overwrite : bool
        Replace an existing output file.
    """

    def __init__(self, source: Path, fmt: str, target: Path | None, overwrite: bool) -> None:
        self.source, self.format, self.target, self.overwrite = source, fmt, target, overwrite
        self.temporary: Path | None = None

    def __enter__(self) -> tuple[Path, Path | None]:
        if self.format == "mcap":
            return self.source, self.target
        from topolog.output.journal import journal_path, journal_temp_path
        from topolog.recording.convert import to_mcap

        assert self.target is not None
        if self.target.exists() and not self.overwrite:
            raise OutputError("exists; pass --force to overwrite it", self.target)
        self.temporary = self.target.with_name(self.target.name + ".tmp")
        # A run killed earlier may have left its temporary conversion and that file's journal:
        # both are ours (the user's bag is never written to), so start afresh.
        for leftover in (journal_path(self.temporary), journal_temp_path(self.temporary)):
            leftover.unlink(missing_ok=True)
        to_mcap(self.source, self.temporary)
        return self.temporary, None

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.temporary is None:
            return
        if exc_type is None:
            assert self.target is not None
            os.replace(self.temporary, self.target)
        else:
            self.temporary.unlink(missing_ok=True)
