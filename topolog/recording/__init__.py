"""topolog.recording: read image and depth streams from MCAP files, ROS 1 bags and rosbag2 bags.

>>> from topolog.recording import open_recording
>>> with open_recording("run.mcap") as rec:          # doctest: +SKIP
...     for frame in rec.frames("/camera/image/compressed"):
...         ...
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from topolog.errors import RecordingError
from topolog.recording.frames import Frame, StreamInfo
from topolog.recording.recording import Recording
from topolog.recording.select import same_topic, select_cameras
from topolog.recording.stats import ReadStats

__all__ = ["Frame", "ReadStats", "Recording", "StreamInfo", "detect_format", "open_recording",
           "same_topic", "select_cameras"]

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_BAG_MAGIC = b"#ROSBAG V2.0\n"


def detect_format(path: str | Path) -> str:
    """``mcap``, ``ros1bag`` or ``rosbag2`` for a log path, by content first and suffix second.

    Raises
    ------
    RecordingError
        Missing path, empty file, or a file that is none of the three.
    """
    p = Path(path)
    if not p.exists():
        raise RecordingError("no such file or folder", p)
    if p.is_dir():
        if (p / "metadata.yaml").exists():
            return "rosbag2"
        raise RecordingError("folder is not a rosbag2 bag (no metadata.yaml); pass the bag "
                             "folder, a .db3 or an .mcap file", p)
    if p.stat().st_size == 0:
        raise RecordingError("the file is empty (0 bytes)", p)
    with open(p, "rb") as f:
        head = f.read(16)
    if head.startswith(_MCAP_MAGIC):
        return "mcap"
    if head.startswith(_BAG_MAGIC):
        return "ros1bag"
    if head.startswith(b"SQLite format 3\0"):
        return "rosbag2"
    if head.startswith(b"#ROSBAG"):
        raise RecordingError(f"unsupported ROS bag version {head[:12]!r} (only V2.0)", p)
    raise RecordingError("not a recording topolog can read (expected MCAP, ROS1 .bag, "
                         "rosbag2 folder or .db3)", p)


def open_recording(path: str | Path, **options: Any) -> Recording:
    """Open a log for reading; use it as a context manager.

    Parameters
    ----------
    path : str or Path
        An ``.mcap`` file (any profile: ros2/CDR, ros1, foxglove protobuf or JSON), a ROS 1 ``.bag``
        (uncompressed, bz2 or lz4 chunks), a rosbag2 folder (with ``metadata.yaml``, split bags
        included) or a bare rosbag2 ``.db3``. A bare ``.mcap`` written by rosbag2 is read as MCAP.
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
