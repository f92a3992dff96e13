"""A non-blocking lock on a log while topolog writes, copies or recovers it.

Exclusive while a log is changed in place or restored; shared while it is only read into a copy,
so any number of ``--output`` runs of one log go together, and none of them reads a log that an
in-place append is cutting.

``flock`` on the log itself: no lock file to leave behind, released by the kernel when the process
dies (a SIGKILLed annotate never leaves a stale lock), and held per open file description, so the
appender's own reads and writes through other descriptors do not disturb it.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from topolog.errors import OutputError


def _holder_pid(fd: int) -> int | None:
    """Best effort: the pid holding a flock on the file ``fd`` refers to, from ``/proc/locks``."""
    st = os.fstat(fd)
    dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        with open("/proc/locks", encoding="ascii", errors="replace") as locks:
            for line in locks:
                fields = line.split()
                # "1: FLOCK  ADVISORY  WRITE 1234 08:01:5678 0 EOF" (blocked waiters have "->")
                if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == dev:
                    return int(fields[4])
    except (OSError, ValueError):
        return None
    return None


class LogLock:
    """Hold ``flock(LOCK_EX | LOCK_NB)`` (``LOCK_SH`` if ``shared``) on ``path`` until released.

    Parameters
    ----------
    path : Path
        The log (its resolved path: a lock through a symlink is the same lock).
    shared : bool
        Take a shared lock: the log is only read.

    Raises
    ------
    OutputError
        When another process holds the lock, or the file cannot be opened.
    """

    def __init__(self, path: Path, *, shared: bool = False) -> None:
        self.path = path
        try:
            self.fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
        except OSError as error:
            raise OutputError(f"cannot open ({error.strerror})", path) from None
        try:
            fcntl.flock(self.fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder_pid(self.fd)
            os.close(self.fd)
            who = f"pid {pid}?" if pid is not None else "pid unknown"
            what = "annotated in place" if shared else "annotated"
            raise OutputError(
                f"is being {what} by another process ({who}); wait for it to finish", path
            ) from None
        except OSError as error:  # no locks on this file system (ENOLCK on some NFS mounts)
            os.close(self.fd)
            raise OutputError(f"cannot be locked ({error.strerror or error}): topolog locks a "
                              "log while it annotates it; copy it to a local disk", path) from None

    def release(self) -> None:
        """Drop the lock (closing the descriptor releases it)."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def appending_process(path: Path) -> str | None:
    """Say who holds ``path``'s exclusive lock (an append in place now), or None if nobody does.

    Returns
    -------
    str or None
        ``"pid N?"`` or ``"pid unknown"``; None when the lock is free or cannot be asked for.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        pid = _holder_pid(fd)
        return f"pid {pid}?" if pid is not None else "pid unknown"
    except OSError:
        return None
    finally:
        os.close(fd)  # (the shared lock, if taken, goes with it)
    return None
