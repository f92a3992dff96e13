"""Write a file under a temporary name and rename it into place only when complete."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from topolog.errors import OutputError, RecordingError, TopologError
from topolog.fileio import exclusive_temp, remove_dead_temps


@contextlib.contextmanager
def atomic_output(dst: Path) -> Iterator[BinaryIO]:
    """Open a new temporary file beside ``dst`` for writing; on success fsync, rename to ``dst``.

    A failure (or a crash) never leaves a half-written file under ``dst``: the temporary file is
    removed and the error re-raised (an ``OSError`` as :class:`OutputError` naming ``dst``). A
    ``dst`` that exists and is no regular file (``/dev/null``, a pipe) is written through as it
    is: renamed over, it would become a plain file. A symbolic link (``/dev/stdout``) is followed:
    the file it names is replaced (the link stays), or written through when it is a pipe. A path
    that is no file name or a folder is refused (:func:`~topolog.output.targets.check_output`).
    """
    from topolog.output.targets import check_output, followed

    check_output(dst)
    dst = followed(dst)  # replaced where it lies, under a temporary name beside it: the link stays
    if os.path.exists(dst) and not os.path.isfile(dst):
        try:
            with open(dst, "wb") as f:
                yield f
        except OSError as error:
            raise _blamed(error, dst, dst) from None
        return
    remove_dead_temps(dst)
    try:
        fd, tmp = exclusive_temp(dst)
    except OSError as error:  # (it names the temporary file: the output's, whatever it says)
        raise OutputError(f"cannot write: {error.strerror or error}", dst) from None
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, dst)
    except OSError as error:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise _blamed(error, dst, tmp) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text_file(path: Path, data: bytes) -> None:
    """Write a report, a layout or a JUnit file whole or not at all (:func:`atomic_output`).

    Raises
    ------
    OutputError
        What :func:`~topolog.output.targets.check_text_output` refuses (a recording there, a
        folder, no file name), or the file cannot be written.
    """
    from topolog.output.targets import check_text_output

    check_text_output(path)
    with atomic_output(path) as handle:
        handle.write(data)


def _blamed(error: OSError, dst: Path, tmp: Path) -> TopologError:
    """Return the error to raise for an ``OSError`` met while ``dst`` was written (as ``tmp``).

    The body of :func:`atomic_output` may read as it writes (a conversion reads the bag): an
    error that names another file is that file's (a :class:`RecordingError`), not the output's.
    A write error names no file (``ENOSPC``), so one that names none is the output's.
    """
    reason = error.strerror or str(error)
    named = error.filename
    if named is not None and os.fspath(named) not in (os.fspath(dst), os.fspath(tmp)):
        return RecordingError(f"cannot read: {reason}", Path(os.fsdecode(named)))
    return OutputError(f"cannot write: {reason}", dst)

