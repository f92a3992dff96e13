"""Recording writers: MCAP (ROS2 CDR), ROS1 ``.bag``, rosbag2 (sqlite3 or mcap storage).

Messages are built once as plain ROS2-shaped dicts; the ROS1 and rosbag2 writers convert them to the
``rosbags`` type classes (ROS1 adds ``header.seq`` and spells ``CameraInfo`` arrays ``D, K, R, P``).
Nothing here reads the clock: every time comes from the caller, compression settings are fixed, so
the same messages give byte-identical files.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np

from topolog.errors import OutputError, ParameterError
from topolog.sim.cdr import encode

FORMATS = ("mcap", "bag", "rosbag2")


class RecordingWriter(Protocol):
    """What the simulator needs from a writer."""

    def write(self, topic: str, msgtype: str, message: dict[str, Any], log_time: int) -> None:
        """Write one message (``msgtype`` like ``sensor_msgs/msg/Image``) at ``log_time`` ns."""

    def close(self) -> None:
        """Finish the file (summary, index)."""


#: The video camera's message type (Foxglove's CompressedVideo as a ROS message), and its fields.
VIDEO_TYPE = "foxglove_msgs/msg/CompressedVideo"
VIDEO_MSG = "builtin_interfaces/Time timestamp\nstring frame_id\nuint8[] data\nstring format\n"


def _typestore(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        # rosbags' Noetic store has geometry_msgs but not tf2_msgs (a ROS 1 bag carries the
        # definition of each type it holds, so readers need nothing more).
        tf = "geometry_msgs/TransformStamped[] transforms"
        store.register(get_types_from_msg(tf, "tf2_msgs/msg/TFMessage"))
    if VIDEO_TYPE not in store.types:
        store.register(get_types_from_msg(VIDEO_MSG, VIDEO_TYPE))
    return store


class McapRos2Writer:
    """MCAP with ROS2 CDR messages, written as mcap-ros2-support's Writer would write them.

    Dicts are packed by :mod:`topolog.sim.cdr` and written through the plain ``mcap`` Writer with
    its defaults kept (zstd chunks, message and chunk indexes, statistics, repeated schemas and
    channels, which Foxglove needs) and the ``ros2msg`` schemas ``rosbags`` generates.
    mcap-ros2-support's own per-field serialiser cost ~0.5 ms per frame, about a tenth of a whole
    frame.

    Parameters
    ----------
    path : Path
    metadata : dict of str to str
        Written as the MCAP metadata record ``topolog.sim``.
    """

    def __init__(self, path: Path, metadata: dict[str, str] | None = None) -> None:
        from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
        from mcap.writer import LIBRARY_IDENTIFIER, Writer

        self._file = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file)
        self._writer.start(profile=Profile.ROS2, library=f"{LIBRARY_IDENTIFIER} topolog.sim")
        self._schema_encoding = SchemaEncoding.ROS2
        self._message_encoding = MessageEncoding.CDR
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._store = _typestore(False)
        self._seq: dict[str, int] = {}
        if metadata:
            self._writer.add_metadata("topolog.sim", metadata)

    def write(self, topic: str, msgtype: str, message: dict[str, Any], log_time: int) -> None:
        """Write one message, registering its schema and channel on first use.

        Parameters
        ----------
        topic : str
            The channel topic.
        msgtype : str
            The ROS2 type, like ``sensor_msgs/msg/Image``.
        message : dict
            The ROS2-shaped message (see :func:`topolog.sim.cdr.encode`).
        log_time : int
            Log and publish time, nanoseconds; the sequence number counts per topic from 0.
        """
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._schemas.get(msgtype)
            if schema is None:
                msgdef, _ = self._store.generate_msgdef(msgtype, ros_version=2)
                schema = self._writer.register_schema(
                    msgtype, self._schema_encoding, msgdef.encode()
                )
                self._schemas[msgtype] = schema
            channel = self._writer.register_channel(topic, self._message_encoding, schema)
            self._channels[topic] = channel
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self._writer.add_message(
            channel, log_time, encode(msgtype, message), log_time, sequence=seq
        )

    def close(self) -> None:
        """Write the summary and footer, and close the file."""
        self._writer.finish()
        self._file.close()


def _to_rosbags(store: Any, msgtype: str, value: dict[str, Any], ros1: bool) -> Any:
    """Build a ``rosbags`` message object from a ROS2-shaped dict."""
    cls = store.types[msgtype]
    _, fields = store.fielddefs[msgtype]
    kwargs: dict[str, Any] = {}
    lower = {k.lower(): v for k, v in value.items()}
    for name, (nodetype, desc) in fields:
        raw: Any = lower.get(name.lower())
        if raw is None:
            if name == "seq":
                raw = 0
            else:
                raise ParameterError(f"{msgtype}: missing field {name!r}")
        kind = int(nodetype)
        if kind == 2:  # a nested message
            kwargs[name] = _to_rosbags(store, desc, raw, ros1)
        elif kind in (3, 4):  # fixed array or sequence
            elem_kind, elem = desc[0]
            if int(elem_kind) == 1 and elem[0] != "string":
                dtype = np.uint8 if elem[0] in ("uint8", "char", "byte") else np.dtype(elem[0])
                if isinstance(raw, bytes | bytearray | memoryview):
                    kwargs[name] = np.frombuffer(raw, dtype=np.uint8)
                else:
                    kwargs[name] = np.asarray(raw, dtype=dtype)
            elif int(elem_kind) == 2:
                kwargs[name] = [_to_rosbags(store, elem, v, ros1) for v in raw]
            else:
                kwargs[name] = list(raw)
        else:
            kwargs[name] = raw
    return cls(**kwargs)


class _RosbagsWriter:
    """Shared write path of the two ``rosbags`` writers: one connection per topic."""

    _ros1 = False

    def __init__(self, writer: Any) -> None:
        self._store = _typestore(self._ros1)
        self._writer = writer
        self._conns: dict[str, Any] = {}

    def write(self, topic: str, msgtype: str, message: dict[str, Any], log_time: int) -> None:
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self._store)
            self._conns[topic] = conn
        msg = _to_rosbags(self._store, msgtype, message, self._ros1)
        if self._ros1:
            data = self._store.serialize_ros1(msg, msgtype)
        else:
            data = self._store.serialize_cdr(msg, msgtype)
        self._writer.write(conn, log_time, data)

    def close(self) -> None:
        self._writer.close()


class Ros1BagWriter(_RosbagsWriter):
    """ROS1 bag v2.0 through ``rosbags.rosbag1.Writer``, lz4-compressed chunks.

    Parameters
    ----------
    path : Path
    """

    _ros1 = True

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
        writer.set_compression(Writer.CompressionFormat.LZ4)
        writer.open()
        super().__init__(writer)


class Rosbag2Writer(_RosbagsWriter):
    """rosbag2 (metadata.yaml + storage file) through ``rosbags.rosbag2.Writer``, version 9.

    Parameters
    ----------
    path : Path
        The bag folder (must not exist).
    storage : str
        ``sqlite3`` or ``mcap``.
    """

    def __init__(self, path: Path, storage: str = "sqlite3") -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugins = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
        if storage not in plugins:
            raise ParameterError(f"unknown rosbag2 storage {storage!r}; use sqlite3 or mcap")
        writer = Writer(path, version=9, storage_plugin=plugins[storage])
        writer.open()
        super().__init__(writer)


def open_writer(
    path: Path, fmt: str, *, metadata: dict[str, str] | None = None, storage: str = "sqlite3"
) -> RecordingWriter:
    """Create the writer for ``fmt`` (one of :data:`FORMATS`) at ``path``.

    Parameters
    ----------
    path : Path
        File for ``mcap`` and ``bag``, folder for ``rosbag2``; must not exist.
    fmt : str
    metadata : dict of str to str or None
        Recorded in MCAP files (the bag formats have no place for it).
    storage : str
        rosbag2 storage plugin.

    Returns
    -------
    RecordingWriter
    """
    if fmt not in FORMATS:
        raise ParameterError(f"unknown format {fmt!r}; use {', '.join(FORMATS)}")
    if path.exists():
        raise OutputError("already exists; remove it or choose another name", path=str(path))
    if not path.parent.exists():
        raise OutputError("folder does not exist", path=str(path.parent))
    try:
        if fmt == "mcap":
            return McapRos2Writer(path, metadata)
        if fmt == "bag":
            return Ros1BagWriter(path)
        return Rosbag2Writer(path, storage)
    except OSError as error:
        raise OutputError(f"cannot write: {error.strerror}", path=str(path)) from None
