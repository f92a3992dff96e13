"""Checks on a path a command is about to write: never an input of it, a folder, or a recording.

Every command that writes a file names it from the command line (``--output``, ``-o``,
``--junit``, ``--summary``), so a slip of the user's (the log's name twice, a tab completion one
file too far) must not replace what they recorded. :func:`check_output` refuses a path that is no
file name, a folder, or one of the command's inputs (a rosbag2 bag's files count as the
bag); :func:`check_text_output` also refuses to put a report, a layout, a JUnit file or a
summary over an existing recording (an MCAP file, a ROS 1 bag, a rosbag2 database), whatever its
name.
"""

from __future__ import annotations

import io
import os
import sys
from collections.abc import Iterable
from pathlib import Path

from topolog.errors import OutputError

#: how the recordings topolog reads begin: MCAP, ROS 1 bag, rosbag2's SQLite database
RECORDING_MAGICS = (b"\x89MCAP", b"#ROSBAG", b"SQLite format 3\x00")


def _is_input(path: Path, source: Path) -> bool:
    """Whether writing ``path`` would write ``source``, or a file of the rosbag2 bag ``source``.

    A folder of logs is no input of its own (a JUnit file may go beside the logs it scores); a
    rosbag2 bag is one recording, every file of it.
    """
    try:
        if os.path.exists(path) and os.path.exists(source) and os.path.samefile(path, source):
            return True
        real, folder = Path(os.path.realpath(path)), Path(os.path.realpath(source))
    except (OSError, RuntimeError, ValueError):  # (a loop of links; a NUL in the name)
        return False
    bag = os.path.isfile(folder / "metadata.yaml")
    return real == folder or (bag and folder in real.parents)


def is_stdout(path: Path) -> bool:
    """Whether ``path`` is the file or pipe the standard output writes (``-o /dev/stdout``).

    A command then says what it wrote on the standard error, not into its own output.
    """
    try:
        a, b = os.stat(path), os.fstat(sys.stdout.fileno())
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def check_output(path: Path, *, inputs: Iterable[Path | str | None] = ()) -> None:
    """Refuse an output path that is no file name, a folder, or one of the command's inputs.

    Parameters
    ----------
    path : Path
        The file the command will write.
    inputs : iterable of Path, str or None
        The files and folders it reads (a URL or None is skipped: nothing local to overwrite).

    Raises
    ------
    OutputError
        Naming ``path`` and what is wrong with it.
    """
    if path.name in ("", ".", ".."):
        raise OutputError("is not a file name; name the file to write", path)
    if os.path.isdir(path):
        raise OutputError("is a folder; name the file to write in it", path)
    for source in inputs:
        if source is None or "://" in str(source):
            continue
        if _is_input(path, Path(source)):
            raise OutputError(f"is what this command reads ({source}); name another file to write",
                              path)


def followed(path: Path) -> Path:
    """Return the file a symbolic link names when that is a file or nothing yet; else ``path``.

    A file written under a temporary name and renamed is renamed to this, so that the link stays
    and the file it names is replaced (a link to a device or a pipe is left to the caller).
    """
    if os.path.islink(path):
        real = Path(os.path.realpath(path))
        if os.path.isfile(real) or not os.path.exists(path):  # a file, or a link to none yet
            return real
    return path


def renamed_output(path: Path, *, inputs: Iterable[Path | str | None] = ()) -> Path:
    """:func:`check_output` for a file made beside its name and renamed into place (an MCAP).

    Returns
    -------
    Path
        Where to rename it: :func:`followed`.

    Raises
    ------
    OutputError
        As :func:`check_output`, or the path is a device, a pipe or a socket: renamed over, it
        would become a plain file (``/dev/null`` replaced for every program on the machine).
    """
    check_output(path, inputs=inputs)
    target = followed(path)
    if os.path.exists(target) and not os.path.isfile(target):
        raise OutputError("is no regular file (a device or a pipe): the MCAP is written beside "
                          "it and renamed over it, which would replace it; name a file", path)
    return target


def check_text_output(path: Path, *, inputs: Iterable[Path | str | None] = ()) -> None:
    """:func:`check_output`, and refuse to write text over an existing recording.

    For the files that are never recordings (a report, a layout, a JUnit file, a summary): one
    that exists and begins as an MCAP file, a ROS 1 bag or a rosbag2 database is a log the user
    named by mistake. A device or a pipe (``/dev/stdout``) is written as it is.

    Raises
    ------
    OutputError
        As :func:`check_output`, or ``path`` holds a recording.
    """
    check_output(path, inputs=inputs)
    try:
        if not os.path.isfile(path):
            return
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError:
        return  # unreadable: writing it will say why
    if head.startswith(RECORDING_MAGICS):
        raise OutputError("is a recording; name another file (topolog never writes text over a "
                          "log)", path)
