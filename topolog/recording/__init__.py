"""topolog.recording: read image and depth streams from MCAP files, ROS 1 bags and rosbag2 bags.

>>> from topolog.recording import open_recording
>>> with open_recording("run.mcap") as rec:          # doctest: +SKIP
...     for frame in rec.frames("/camera/image/compressed"):
...         ...
"""

from __future__ import annotations

import os
import shlex
import stat
from pathlib import Path
from typing import Any

from topolog.errors import RecordingError
from topolog.recording.frames import Frame, StreamInfo
from topolog.recording.mcap import MAGIC as MCAP_MAGIC
from topolog.recording.recording import Recording
from topolog.recording.select import same_topic, select_cameras
from topolog.recording.stats import ReadStats

__all__ = ["Frame", "ReadStats", "Recording", "StreamInfo", "detect_format", "open_recording",
           "same_topic", "select_cameras"]

_BAG_MAGIC = b"#ROSBAG V2.0\n"


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "a special file"


def _holds_images(folder: Path) -> bool:
    """Tell whether a folder holds PNG or JPEG files (a look at its first 1000 entries)."""
    from topolog.recording.importer import IMAGE_SUFFIXES  # the files topolog import takes

    try:
        with os.scandir(folder) as entries:
            for i, entry in enumerate(entries):
                if i >= 1000:
                    break
                if entry.name.lower().endswith(IMAGE_SUFFIXES):
                    return True
    except OSError:
        return False
    return False


def detect_format(path: str | Path) -> str:
    """``mcap``, ``ros1bag`` or ``rosbag2`` for a log path, by content first and suffix second.

    Only a regular file or a rosbag2 folder is opened: a FIFO, socket or device is refused from
    its ``stat`` (opening a FIFO would wait for a writer forever).

    Raises
    ------
    RecordingError
        Missing path, empty file, a path that is not a regular file or folder, or a file that is
        none of the three.
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        raise RecordingError("no such file or folder", p) from None
    except OSError as error:
        raise RecordingError(f"cannot read it ({error.strerror})", p) from None
    if stat.S_ISDIR(mode):
        if (p / "metadata.yaml").exists():
            return "rosbag2"
        if _holds_images(p):
            raise RecordingError("is a folder of image files, not a log; turn it into one with "
                                 f"'topolog import {shlex.quote(str(p))} OUT.mcap --rate HZ' "
                                 "(or --times names|exif|FILE)", p)
        raise RecordingError("folder is not a rosbag2 bag (no metadata.yaml); pass the bag "
                             "folder, a .db3 or an .mcap file", p)
    if not stat.S_ISREG(mode):
        # Opening a FIFO blocks until a writer comes; a device never ends: refuse before opening.
        raise RecordingError(f"is {_kind(mode)}, not a regular file; pass a log file or a rosbag2 "
                             "folder", p)
    if p.stat().st_size == 0:
        raise RecordingError("the file is empty (0 bytes)", p)
    try:
        with open(p, "rb") as f:
            head = f.read(16)
    except OSError as error:
        raise RecordingError(f"cannot read it ({error.strerror})", p) from None
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(_BAG_MAGIC):
        return "ros1bag"
    if head.startswith(b"SQLite format 3\0"):
        return "rosbag2"
    if head.startswith(b"#ROSBAG"):
        raise RecordingError(f"unsupported ROS bag version {head[:12]!r} (only V2.0)", p)
    from topolog.recording.video_import import is_video

    if is_video(p):
        raise RecordingError("is a video file, not a log; turn it into one with 'topolog import "
                             f"{shlex.quote(str(p))} OUT.mcap'", p)
    raise RecordingError("not a recording topolog can read (expected MCAP, ROS1 .bag, "
                         "rosbag2 folder or .db3)", p)


def open_recording(path: str | Path, **options: Any) -> Recording:
    """Open a log for reading; use it as a context manager.

    Parameters
    ----------
    path : str or Path
        A URL (``s3://bucket/run.mcap``: an MCAP file in object storage, read by range requests,
        :mod:`topolog.recording.remote`), or an ``.mcap`` file (any profile: ros2/CDR, ros1,
        foxglove protobuf or JSON), a ROS 1 ``.bag`` (uncompressed, bz2 or lz4 chunks), a rosbag2
        folder (with ``metadata.yaml``, split bags included) or a bare rosbag2 ``.db3``. A bare
        ``.mcap`` written by rosbag2 is read as MCAP.
    verify_crc : bool, optional
        MCAP only: check chunk CRCs (default True); corrupt chunks are skipped with a warning.

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        The file is missing, empty, of an unknown format, or unreadable; the message names it.
    """
    if isinstance(path, str) and "://" in path:
        from topolog.recording.remote import is_url, open_remote_recording

        if is_url(path):
            return open_remote_recording(path, **options)  # type: ignore[no-any-return]
    p = Path(path)
    fmt = detect_format(p)
    stats = ReadStats()
    unknown = set(options) - {"verify_crc"}
    if unknown:
        raise RecordingError(f"unknown open_recording options {sorted(unknown)}", p)
    if fmt == "mcap":
        from topolog.recording.mcap import McapFileSource

        source: Any = McapFileSource(p, stats, verify_crc=bool(options.get("verify_crc", True)))
    else:
        from topolog.recording.rosbag import RosbagSource

        source = RosbagSource(p, stats)
    return Recording(p, source, stats)
