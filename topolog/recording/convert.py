"""Convert a ROS 1 bag or a rosbag2 bag into an MCAP file, message bytes untouched.

This is how ``annotate`` builds ``LOG.topolog.mcap`` from a bag (bags are never modified): every
message is copied with its topic, log time and serialized bytes; schemas are the bag's own message
definitions (``ros1msg`` for ROS 1, ``ros2msg``/``ros2idl`` for rosbag2). The mcap Writer's defaults
are kept (chunk and message indexes, statistics, zstd chunks) because Foxglove needs them.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from topolog.errors import RecordingError
from topolog.output.atomic import atomic_output
from topolog.recording import detect_format
from topolog.recording.stats import ReadStats

log = logging.getLogger(__name__)


def _ros1_name(msgtype: str) -> str:
    # rosbags names every type ROS 2 style (pkg/msg/Type); the ros1 profile wants pkg/Type.
    return msgtype.replace("/msg/", "/", 1)


def _schema(conn: Any, ros1: bool, store: Any) -> tuple[str, str, bytes]:
    """``(name, encoding, data)`` of the MCAP schema for a rosbags connection."""
    from rosbags.interfaces import MessageDefinitionFormat

    text = conn.msgdef.data or ""
    if ros1:
        return _ros1_name(conn.msgtype), "ros1msg", text.encode()
    if conn.msgdef.format == MessageDefinitionFormat.IDL and text:
        return conn.msgtype, "ros2idl", text.encode()
    if not text.strip() or len(text.strip().splitlines()) == 1 and text.strip() == conn.msgtype:
        try:
            text = store.generate_msgdef(conn.msgtype, ros_version=2)[0]
        except Exception:  # noqa: BLE001 - a type the store does not know keeps an empty schema
            log.warning("no message definition for %s; its schema is left empty", conn.msgtype)
            text = ""
    return conn.msgtype, "ros2msg", text.encode()


def to_mcap(src_recording_path: str | Path, dst_path: str | Path, *,
            shown: str | Path | None = None) -> None:
    """Write every message of a ROS 1 bag or rosbag2 bag into a new MCAP file.

    Parameters
    ----------
    src_recording_path : str or Path
        A ROS 1 ``.bag`` (any chunk compression), a rosbag2 folder or a bare ``.db3``.
    dst_path : str or Path
        The MCAP to write (profile ``ros1`` or ``ros2``). It is written under a temporary name and
        renamed at the end, so a crash never leaves a half-written file under ``dst_path``.
    shown : str or Path, optional
        The name to say it was converted into (``dst_path`` is a temporary file of it).

    A damaged chunk of a ROS 1 bag is left out, said and counted; the copy then holds the rest.

    Raises
    ------
    RecordingError
        The source cannot be read (or a damaged part of it ends the read before its end), or it
        is already an MCAP file.
    OutputError
        The destination cannot be written.
    """
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    from topolog.recording.rosbag import RosbagSource

    src = Path(src_recording_path)
    dst = Path(dst_path)
    fmt = detect_format(src)
    if fmt == "mcap":
        raise RecordingError("is already an MCAP file; nothing to convert", src)
    stats = ReadStats()
    source = RosbagSource(src, stats)
    ros1 = fmt == "ros1bag"
    store = get_typestore(Stores.ROS2_HUMBLE)
    with source, atomic_output(dst) as out:
        writer = Writer(out)
        writer.start(profile="ros1" if ros1 else "ros2", library="topolog convert")
        schemas: dict[tuple[str, str, bytes], int] = {}
        channels: dict[int, int] = {}
        by_key: dict[tuple[str, int], int] = {}
        for conn in source.connections():
            key = _schema(conn, ros1, store)
            if key not in schemas:
                schemas[key] = writer.register_schema(key[0], key[1], key[2])
            chan_key = (conn.topic, schemas[key])
            if chan_key not in by_key:
                encoding = "ros1" if ros1 else getattr(conn.ext, "serialization_format", "cdr")
                by_key[chan_key] = writer.register_channel(conn.topic, encoding, schemas[key])
            channels[conn.id] = by_key[chan_key]
        count = before_1970 = 0
        for conn, log_time, raw in source.iter_connections():
            if log_time < 0:  # rosbag2 times are int64, MCAP's uint64: a corrupt record
                before_1970 += 1
                continue
            writer.add_message(channels[conn.id], log_time, raw, log_time)
            count += 1
        if before_1970:
            log.warning("%s: %d messages with a log time before 1970 are left out of the MCAP "
                        "copy (MCAP log times are unsigned)", src, before_1970)
        if stats.truncated:
            raise RecordingError("the bag is damaged; not converting a partial copy", src)
        writer.finish()
    log.info("%s: converted %d messages into %s", src, count, shown or dst)
