"""Where one log's annotations go: in place, into a copy, a sidecar, or a conversion of a bag.

* An MCAP input is appended to in place (journaled; see :mod:`topolog.output.mcap_append`), or
  copied to ``output`` with the annotations when given.
* With ``sidecar``, an MCAP input (a local file or a URL) is only read: topolog's channels go into
  ``<file name>.topolog.mcap`` beside it, or ``output`` (:mod:`topolog.output.sidecar`).
* A ROS1 bag or a rosbag2 input is never modified: its messages are converted into
  ``<name>.topolog.mcap`` beside it (or ``output``), and the annotations are appended to that file.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

from topolog.errors import OutputError

log = logging.getLogger(__name__)


def default_output(path: Path, fmt: str) -> Path | None:
    """Where annotations of ``path`` go when no ``--output`` is given (None = in place)."""
    if fmt == "mcap":
        return None
    name = path.name[: -len(path.suffix)] if path.is_file() and path.suffix else path.name
    return path.parent / f"{name}.topolog.mcap"


def sidecar_target(
    source: Path | str, output: str | Path | None, fmt: str, sidecar: bool
) -> Path | str | None:
    """Return where annotations of ``source`` go: ``output``, its sidecar, or the default.

    Parameters
    ----------
    source : Path or str
        The log (a str for a URL).
    output : str or Path or None
        ``--output`` (a URL stays a str).
    fmt : str
        The log's format.
    sidecar : bool
        Write a sidecar (MCAP logs only).
    """
    from topolog.output.sidecar import sidecar_path
    from topolog.recording.remote import local_or_url

    if sidecar:
        return sidecar_path(source) if output is None else local_or_url(output)
    if output is not None:
        return Path(output)
    return default_output(Path(source), fmt)


def current_sidecar(
    target: Path | str | None, source: Path | str, log_file: Any
) -> dict[str, str] | None:
    """Return the ``topolog`` record of the sidecar at ``target`` if it belongs to the log as is.

    A file there that is not a sidecar, or a sidecar of another version of the log, is not current
    (said in a warning): it is annotated again.
    """
    from topolog.output.sidecar import check_sidecar, read_sidecar

    if target is None:
        return None
    try:
        metadata = read_sidecar(target)
        return None if metadata is None else check_sidecar(target, source, metadata, log_file)
    except OutputError as error:
        log.warning("%s; annotating it again", error)
        return None


class AnnotationTarget:
    """Context giving a function that opens the annotation sink for this log and target.

    For an MCAP input the sink appends to it in place or copies it to ``target``; with ``sidecar``
    it is a :class:`~topolog.output.sidecar.SidecarSink` writing ``target``. For a bag or rosbag2
    input the recording is first converted into a temporary MCAP beside the final output; the sink
    appends to it in place, and it is renamed to the final name only once complete, so the final
    name never holds a half-written file.

    Parameters
    ----------
    source : Path
        The input log.
    fmt : str
        Its format (``Recording.format``).
    target : Path, str or None
        The output file (a str for a URL: sidecars only), None to append to an MCAP input in
        place.
    overwrite : bool
        Replace an existing output file.
    sidecar : bool
        Write a sidecar at ``target`` (an MCAP input only).
    log_file : binary file, optional
        The log, open (a remote log's :class:`~topolog.recording.remote.RemoteFile`).
    """

    def __init__(self, source: Path | str, fmt: str, target: Path | str | None, overwrite: bool,
                 *, sidecar: bool = False, log_file: Any = None) -> None:
        self.source, self.format, self.target, self.overwrite = source, fmt, target, overwrite
        self.sidecar, self.log_file = sidecar, log_file
        self.temporary: Path | None = None

    def __enter__(self) -> Callable[[], Any]:
        from topolog.output import AnnotationSink

        if self.sidecar:
            from topolog.output.sidecar import SidecarSink

            assert self.target is not None
            target = self.target
            return lambda: SidecarSink.open_sidecar(self.source, target,
                                                    replace_other=self.overwrite,
                                                    log_file=self.log_file)
        if self.format == "mcap":
            return lambda: AnnotationSink.open(self.source, output=self.target, force=True)
        from topolog.fileio import exclusive_temp, remove_dead_temps
        from topolog.recording.convert import to_mcap

        assert isinstance(self.target, Path) and isinstance(self.source, Path)
        if self.target.exists() and not self.overwrite and not self._own_conversion():
            raise OutputError("exists; pass --force to overwrite it", self.target)
        # The conversion is annotated under a name of its own (two runs of one bag never share
        # one); what runs killed before left there (a copy as large as the bag, its journal) goes.
        remove_dead_temps(self.target)
        try:
            fd, self.temporary = exclusive_temp(self.target)
        except OSError as error:
            raise OutputError(f"cannot write ({error.strerror or error})", self.target) from None
        os.close(fd)
        try:
            to_mcap(self.source, self.temporary, shown=self.target)
        except BaseException:
            self.temporary.unlink(missing_ok=True)
            raise
        temporary = self.temporary
        return lambda: AnnotationSink.open(temporary, output=None, force=True)

    def _own_conversion(self) -> bool:
        """Whether the file at the bag's default output is topolog's conversion of this bag.

        Annotating a bag again then replaces it, as annotating an MCAP log again replaces its
        annotations; any other file there (another tool's, another bag's, ``--output``) needs
        ``--force``.
        """
        from topolog.output import read_topolog_metadata

        assert isinstance(self.target, Path) and isinstance(self.source, Path)
        if self.target != default_output(self.source, self.format):
            return False
        try:
            metadata = read_topolog_metadata(self.target) if self.target.is_file() else None
        except OutputError:  # not an indexed MCAP: not ours
            return False
        return metadata is not None and (metadata.get("input"), metadata.get("input_format")) == (
            self.source.name, self.format)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.temporary is None:
            return
        if exc_type is None:
            assert isinstance(self.target, Path)
            os.replace(self.temporary, self.target)
        else:
            self.temporary.unlink(missing_ok=True)
