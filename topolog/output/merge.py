"""Join a log and its sidecar into one annotated copy, for viewers that open one file at a time.

Foxglove Studio 1.48 (the open-source core) opens a single MCAP file; newer Foxglove apps and
Lichtblick open several together. :func:`merge_sidecar` writes the copy that
``topolog annotate LOG --output COPY`` would have written, without computing anything again: the
sidecar's channels, schemas, messages and metadata appended to a copy of the log through the same
:class:`~topolog.output.mcap_append.AnnotationSink`. The sidecar holds the messages in the sink's
own order and its channel ids are the ones an append to this log gets, so the copy is byte for byte
the ``--output`` one (tested).

The log is only read; the sidecar must belong to the log as it is now
(:func:`~topolog.output.sidecar.check_sidecar`).
"""

from __future__ import annotations

from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader

from topolog.errors import OutputError
from topolog.output.append_base import RESERVED_KEYS, TOPOLOG_METADATA
from topolog.output.mcap_append import AnnotationSink
from topolog.output.sidecar import IDENTITY_KEYS, check_sidecar, sidecar_path
from topolog.recording.remote import is_url


def merge_sidecar(
    log_path: str | Path,
    output: str | Path,
    *,
    sidecar: str | Path | None = None,
    overwrite: bool = False,
) -> Path:
    """Write ``output``: a copy of the log with its sidecar's annotations appended.

    Parameters
    ----------
    log_path : str or Path
        The MCAP log (local).
    output : str or Path
        The annotated copy to write (never the log itself).
    sidecar : str or Path, optional
        The sidecar; default: the one beside the log (``<log>.topolog.mcap``).
    overwrite : bool
        Replace an existing ``output``.

    Returns
    -------
    Path
        ``output``.

    Raises
    ------
    OutputError
        A URL was given, the sidecar is missing, is not the log's sidecar (another version of the
        log, or not a sidecar), or cannot be read; or the copy cannot be written.
    """
    for location in (log_path, output, sidecar):
        if location is not None and is_url(location):
            raise OutputError("merge works on local files; download the log and sidecar first",
                              location)
    from topolog.output.targets import renamed_output

    log_path = Path(log_path)
    if not log_path.is_file():
        raise OutputError("no such file" if not log_path.exists() else
                          "is not a file: merge takes an MCAP log", log_path)
    from topolog.recording import detect_format

    if (fmt := detect_format(log_path)) != "mcap":
        kind = {"ros1bag": "ROS 1 bag", "rosbag2": "rosbag2 bag"}.get(fmt, fmt)
        raise OutputError(f"is a {kind}, not an MCAP log: a bag is never given a sidecar "
                          "(annotate writes its annotated copy, <name>.topolog.mcap)", log_path)
    side = Path(sidecar) if sidecar is not None else Path(sidecar_path(log_path))
    output = renamed_output(Path(output), inputs=(log_path, side))
    if not side.exists():
        raise OutputError(f"has no sidecar (no {side}); run `topolog annotate --sidecar` first",
                          log_path)
    check_sidecar(side, log_path)
    with side.open("rb") as f, AnnotationSink.open(log_path, output, overwrite) as sink:
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None:
                raise OutputError("has no summary; annotate the log again with --sidecar", side)
            ids: dict[int, int] = {}
            for cid in sorted(summary.channels):  # the order they were added in
                channel = summary.channels[cid]
                schema = summary.schemas.get(channel.schema_id)
                ids[cid] = sink.add_channel(
                    channel.topic,
                    message_encoding=channel.message_encoding,
                    schema_name=schema.name if schema else "",
                    schema_encoding=schema.encoding if schema else "",
                    schema_data=schema.data if schema else b"",
                    metadata=channel.metadata,
                )
            # in file order: the sink's own (log time, channel, insertion) order
            for _, channel, message in reader.iter_messages(log_time_order=False):
                sink.write(ids[channel.id], message.log_time, message.data, message.publish_time)
            for record in reader.iter_metadata():
                values = dict(record.metadata)
                if record.name == TOPOLOG_METADATA:  # what the sink writes itself, and the
                    for key in (*RESERVED_KEYS, *IDENTITY_KEYS):  # sidecar's own identity
                        values.pop(key, None)
                sink.set_metadata(record.name, values)
        except (McapError, KeyError, ValueError) as error:
            raise OutputError(f"cannot be read as a sidecar ({error})", side) from None
    return Path(output)


__all__ = ["merge_sidecar"]
