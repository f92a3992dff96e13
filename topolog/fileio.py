"""Low-level file writes shared by the output stages and the pipeline's spill files."""

from __future__ import annotations

import errno
import os
import re
import secrets
import socket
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


#: longest file name (bytes) of the usual file systems
_NAME_MAX = 255


def _host() -> str:
    """Return the machine's name as a temporary file's name holds it (no '/' or '@', short)."""
    return re.sub(r"[^A-Za-z0-9.-]", "_", socket.gethostname())[:64] or "localhost"


def exclusive_temp(dst: Path) -> tuple[int, Path]:
    """Create a new, empty temporary file beside ``dst`` for writing it; return ``(fd, path)``.

    The name is hidden and unique (``.<name>.topolog-<pid>@<host>-<random>.tmp``) and the file is
    created exclusively, so no file of the user's (a ``report.xml.tmp`` of their own) and no
    other run's temporary file is ever opened, truncated or later removed in its place. The
    process and machine in the name let a later run remove what a killed one left
    (:func:`remove_dead_temps`). Its mode is that of a new file (0666 less the umask), which the
    final name keeps.
    """
    owner = f"{os.getpid()}@{_host()}"
    if len(os.fsencode(f".{dst.name}.topolog-{owner}-01234567.tmp")) > _NAME_MAX:
        owner = "0@"  # (a long name: the owner left out, so no later run removes it)
    for _ in range(100):
        path = dst.with_name(f".{dst.name}.topolog-{owner}-{secrets.token_hex(4)}.tmp")
        try:
            return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666), path
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(dst))


def remove_dead_temps(dst: Path) -> list[Path]:
    """Remove what runs killed on this machine (SIGKILL, the out-of-memory killer) left by ``dst``.

    Those are :func:`exclusive_temp` files for ``dst``, and files named after them (a journal, a
    temporary file of a temporary file), whose process is gone: a conversion killed halfway
    leaves a copy as large as the log, and a batch retried after the out-of-memory killer one
    per try. A file of a process still running, or of another machine (a shared folder, where
    a process number means nothing here), is never touched. (A process of another PID namespace
    under the same host name looks gone: that run then fails, never touching a recording.)

    Returns
    -------
    list of Path
        The files removed.
    """
    pattern = re.compile(r"\.+" + re.escape(dst.name) + r"\.topolog-(\d+)@(.+?)-[0-9a-f]{8}\.tmp")
    removed: list[Path] = []
    try:
        entries = list(os.scandir(dst.parent if str(dst.parent) else "."))
    except OSError:
        return removed
    host = _host()
    for entry in entries:
        match = pattern.match(entry.name)
        if match is None or match.group(2) != host or not _gone(int(match.group(1))):
            continue
        try:
            os.unlink(entry.path)
        except OSError:
            continue
        removed.append(Path(entry.path))
    return removed


def _gone(pid: int) -> bool:
    """Whether no process ``pid`` runs on this machine."""
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except (PermissionError, OverflowError, OSError):
        return False  # (another user's process: running)
    return False
