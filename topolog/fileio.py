"""Low-level file writes shared by the output stages and the pipeline's spill files."""

from __future__ import annotations

import errno
import os
import secrets
from pathlib import Path


def pwrite_all(fd: int, data: bytes | memoryview, offset: int) -> None:
    """Write all of ``data`` into ``fd`` at ``offset``.

    ``os.pwrite`` may write less than it is given (a disk nearly full, a signal): a short write
    left unchecked leaves a hole that a later ``ftruncate`` turns into zeros without an error.

    Raises
    ------
    OSError
        ``ENOSPC`` when the system writes nothing at all, or the write's own error.
    """
    view = memoryview(data)
    while view:
        written = os.pwrite(fd, view, offset)
        if written <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        view, offset = view[written:], offset + written


def exclusive_temp(dst: Path) -> tuple[int, Path]:
    """Create a new, empty temporary file beside ``dst`` for writing it; return ``(fd, path)``.

    The name is hidden and unique (``.<name>.topolog-<random>.tmp``) and the file is created
    exclusively, so no file of the user's (a ``report.xml.tmp`` of their own) and no other run's
    temporary file is ever opened, truncated or later removed in its place. Its mode is that of
    a new file (0666 less the umask), which the final name keeps.
    """
    for _ in range(100):
        path = dst.with_name(f".{dst.name}.topolog-{secrets.token_hex(4)}.tmp")
        try:
            return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666), path
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(dst))
