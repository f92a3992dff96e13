"""The copy of a log (``annotate --output``) made while the log is being annotated.

A copy holds the original bytes up to the cut, then the new tail. The original part is known as
soon as the sink opens (:mod:`topolog.output.append_base` reads only the footer and summary), so
a background thread copies it (in the kernel where it can: ``copy_file_range``) and flushes it to
disk while the frames are decoded; the commit only adds the bridge and the tail and flushes those.
Copy and flush of a log cost about 5 % of annotating it, on one thread, when done at the commit.

The copy is written into an anonymous file in the target's folder (``O_TMPFILE``): a process
killed before the commit leaves nothing behind, and the target appears complete or not at all
(a link when it does not exist yet; over an existing one, a link under a temporary name and a
rename). Where anonymous files are not supported, the copy is written under the temporary name
``.<name>.topolog-tmp`` from the start, as before. The source is never written; its size and
modification time are checked at the commit, so a log changed meanwhile is not copied half old.
"""

from __future__ import annotations

import errno
import os
import threading
from collections.abc import Callable
from pathlib import Path

from topolog.errors import OutputError
from topolog.fileio import pwrite_all
from topolog.output.faults import checkpoint
from topolog.output.journal import fsync_dir
from topolog.output.mcap_layout import describe

#: bytes per ``copy_file_range`` call of the background copy: big enough that the calls cost
#: nothing, small enough that a cancelled copy stops within a few milliseconds
COPY_PIECE = 8 << 20
#: flush a file's data (``fdatasync``; macOS has only ``fsync``)
_datasync = getattr(os, "fdatasync", os.fsync)
#: errors with which a file system refuses ``copy_file_range`` (and older kernels across devices)
_NO_KERNEL_COPY = (errno.EXDEV, errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP)
#: errors with which a file system or kernel refuses ``O_TMPFILE``
_NO_ANONYMOUS = (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL, errno.ENOENT)


def copy_temp(target: Path) -> Path:
    """Name the temporary file a copy is renamed from, beside ``target``.

    Parameters
    ----------
    target : Path
        The copy's final path.

    Returns
    -------
    Path
        ``.<name>.topolog-tmp`` in the target's directory.
    """
    return target.with_name(f".{target.name}.topolog-tmp")


def _open_anonymous(folder: Path) -> int | None:
    """Open an unnamed file in ``folder`` that the kernel frees on close (None: unsupported)."""
    flag = getattr(os, "O_TMPFILE", 0)
    if not flag or not os.path.isdir("/proc/self/fd"):  # linked into place through /proc
        return None
    try:
        return os.open(folder, flag | os.O_RDWR | os.O_CLOEXEC, 0o666)
    except OSError as error:
        if error.errno in _NO_ANONYMOUS:
            return None
        raise


def copy_range(
    src: int,
    dst: int,
    length: int,
    *,
    src_offset: int = 0,
    dst_offset: int = 0,
    piece: int | None = None,
    step: str = "copy_piece",
    stop: threading.Event | None = None,
) -> None:
    """Copy ``length`` bytes of ``src`` from ``src_offset`` to ``dst`` at ``dst_offset``.

    In the kernel (``copy_file_range``) where the system and file system allow it, else read and
    written; at most ``piece`` bytes a call (default :data:`COPY_PIECE`), passing the checkpoint
    ``step`` after each (none if empty). ``stop`` set ends the copy early.

    Raises
    ------
    EOFError
        ``src`` ended before ``length`` bytes.
    """
    kernel_copy = getattr(os, "copy_file_range", None)  # Linux only
    piece = piece or COPY_PIECE
    done = 0
    while done < length and not (stop is not None and stop.is_set()):
        n = min(piece, length - done)
        if kernel_copy is not None:
            try:
                n = kernel_copy(src, dst, n, src_offset + done, dst_offset + done)
            except OSError as error:
                if error.errno not in _NO_KERNEL_COPY:
                    raise
                kernel_copy = None
                continue
        else:
            data = os.pread(src, n, src_offset + done)
            n = len(data)
            pwrite_all(dst, data, dst_offset + done)
        if n == 0:
            raise EOFError("ended early while being copied")
        done += n
        if step:
            checkpoint(step)


class PrefixCopy:
    """The first ``length`` bytes of ``source``, copied in a thread into a new file for ``target``.

    Use :meth:`start`; then :meth:`finish` once (it writes the rest and puts the file at
    ``target``) or :meth:`cancel` (the target is never touched). Errors of the thread are raised
    by :meth:`finish`.

    Parameters
    ----------
    source : Path
        The log to copy (never written).
    length : int
        Bytes to copy from its start.
    target : Path
        Where the finished copy goes.
    shown : Path
        The log's name in error messages (the path the user gave).
    """

    def __init__(self, source: Path, length: int, target: Path, *, shown: Path) -> None:
        self.target = target
        self._shown = shown
        self._length = length
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._src = os.open(source, os.O_RDONLY | os.O_CLOEXEC)
        info = os.fstat(self._src)
        #: (size, modification time) of the source when the copy began
        self._source_state = (info.st_size, info.st_mtime_ns)
        try:
            fd = _open_anonymous(target.parent)
            self._named: Path | None = None
            if fd is None:
                self._named = copy_temp(target)
                fd = os.open(self._named, os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC,
                             0o666)
        except BaseException:
            os.close(self._src)
            raise
        self._dst = fd
        self._thread = threading.Thread(target=self._run, name="topolog-copy", daemon=True)

    @classmethod
    def start(cls, source: Path, length: int, target: Path, *, shown: Path) -> PrefixCopy:
        """Open the copy's file and start copying (see the class for the parameters)."""
        copy = cls(source, length, target, shown=shown)
        try:
            copy._thread.start()
        except BaseException:
            copy.cancel()
            raise
        return copy

    # -------------------------------------------------------------------------------- the thread
    def _run(self) -> None:
        try:
            copy_range(self._src, self._dst, self._length, stop=self._stop)
            if not self._stop.is_set():
                _datasync(self._dst)  # the bulk of the flush, while the frames are decoded
                checkpoint("copy_prefix_synced")
        except BaseException as error:  # handed to finish()
            self._error = error

    # ----------------------------------------------------------------------------- the commit
    def finish(self, write_rest: Callable[[int], None], *, expected_size: int) -> Path:
        """Wait for the copy, write the rest, flush, and put the file at ``target``.

        Parameters
        ----------
        write_rest : callable
            Called with the copy's file descriptor to write everything after the prefix (with
            ``os.pwrite`` or ``copy_file_range`` at explicit offsets).
        expected_size : int
            The source's size when its layout was read: a source of another size, or one modified
            since the copy began, is refused.

        Returns
        -------
        Path
            ``target``.

        Raises
        ------
        OutputError
            The source changed, could not be read, or the copy could not be written.
        """
        try:
            self._thread.join()
            if isinstance(self._error, EOFError):
                raise OutputError("ended early while being copied", self._shown)
            if self._error is not None:
                raise self._error
            info = os.fstat(self._src)
            if info.st_size != expected_size:
                raise OutputError("changed size while it was being annotated", self._shown)
            if (info.st_size, info.st_mtime_ns) != self._source_state:
                raise OutputError("was modified while it was being annotated", self._shown)
            write_rest(self._dst)
            os.fsync(self._dst)
            checkpoint("copy_built")
            self._place()
            fsync_dir(self.target.parent)
        except OSError as error:
            raise OutputError(f"cannot write ({describe(error)})", self.target) from None
        finally:
            self._close()
        return self.target

    def _place(self) -> None:
        """Give the finished file its name: ``target``, replacing any file there."""
        temp = copy_temp(self.target)
        if self._named is None:
            try:
                if self._link(self.target.name):  # atomic: the target whole or absent
                    return
                # An existing target (--force) cannot be linked over: link beside it, rename.
                temp.unlink(missing_ok=True)  # a copy left by a run killed between the two
                if not self._link(temp.name):
                    raise FileExistsError(errno.EEXIST, "another run is writing it", str(temp))
                self._named = temp  # removed again if the rename fails
                checkpoint("copy_linked")
            except FileExistsError:
                raise  # another run's copy: never written over (the OSError fallback would)
            except OSError:
                # No linking through /proc here (a restricted container): copy it under the
                # temporary name instead, as the commit did before copies were made ahead.
                temp.unlink(missing_ok=True)  # a copy left by a run killed before its rename
                fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
                self._named = temp  # ours now: removed again if the copy or rename fails
                try:
                    copy_range(self._dst, fd, os.fstat(self._dst).st_size, step="")
                    os.fsync(fd)
                finally:
                    os.close(fd)
        os.replace(temp, self.target)
        self._named = None

    def _link(self, name: str) -> bool:
        """Link the anonymous file as ``name`` in the target's folder; False if that exists."""
        folder = os.open(self.target.parent, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        try:
            # A directory fd makes Python call linkat(AT_SYMLINK_FOLLOW); with the defaults it
            # calls link(2), which links the /proc symbolic link itself and fails (EXDEV).
            os.link(f"/proc/self/fd/{self._dst}", name, dst_dir_fd=folder, follow_symlinks=True)
        except FileExistsError:
            return False
        finally:
            os.close(folder)
        return True

    def cancel(self) -> None:
        """Stop the copy and drop it; the target is never touched. Idempotent."""
        self._stop.set()
        self._close()

    def _close(self) -> None:
        if self._src < 0:
            return
        self._stop.set()
        if self._thread.ident is not None:  # started
            self._thread.join()
        os.close(self._src)
        os.close(self._dst)
        self._src = self._dst = -1
        if self._named is not None:
            self._named.unlink(missing_ok=True)
            self._named = None
