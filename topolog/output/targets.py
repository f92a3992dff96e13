"""Checks on a path a command is about to write: never an input of it, a folder, or a recording.

Every command that writes a file names it from the command line (``--output``, ``-o``,
``--junit``, ``--summary``), so a slip of the user's (the log's name twice, a tab completion one
file too far) must not replace what they recorded. :func:`check_output` refuses a path that is no
file name, a folder, or one of the command's inputs (a rosbag2 folder's files count as the
folder); :func:`check_text_output` also refuses to put a report, a layout, a JUnit file or a
summary over an existing recording (an MCAP file, a ROS 1 bag, a rosbag2 database), whatever its
name.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from topolog.errors import OutputError

#: how the recordings topolog reads begin: MCAP, ROS 1 bag, rosbag2's SQLite database
RECORDING_MAGICS = (b"\x89MCAP", b"#ROSBAG", b"SQLite format 3\x00")


def _is_input(path: Path, source: Path) -> bool:
    """Whether writing ``path`` would write ``source``, or a file inside the folder ``source``."""
    try:
        if path.exists() and source.exists() and os.path.samefile(path, source):
            return True
        real, folder = path.resolve(), source.resolve()
    except OSError:
        return False
    return real == folder or (source.is_dir() and folder in real.parents)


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
    if path.is_dir():
        raise OutputError("is a folder; name the file to write in it", path)
    for source in inputs:
        if source is None or "://" in str(source):
            continue
        if _is_input(path, Path(source)):
            raise OutputError(f"is what this command reads ({source}); name another file to write",
                              path)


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
        if not path.is_file():
            return
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError:
        return  # unreadable: writing it will say why
    if head.startswith(RECORDING_MAGICS):
        raise OutputError("is a recording; name another file (topolog never writes text over a "
                          "log)", path)
