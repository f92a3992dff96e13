"""Logs for the object-storage tests, made from a few frames of a bundled fixture."""

from __future__ import annotations

from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from tests.paths import FIXTURES

CAMERA = "/camera/image/compressed"
SECOND = "/camera2/image/compressed"


def two_camera_log(path: Path, frames: int = 40, repeat: int = 4) -> Path:
    """Write campus_pano's first frames on two camera topics, each topic in chunks of its own.

    The second camera is the bigger stream (each frame ``repeat`` times, at ``repeat`` times the
    rate), and its messages are written after the first's (MCAP allows chunks whose time ranges
    overlap), so reading the first stream through the index fetches a fraction of the file.
    """
    with open(FIXTURES / "campus_pano.mcap", "rb") as f:
        reader = make_reader(f)
        picked = []
        for schema, channel, message in reader.iter_messages(topics=[CAMERA,
                                                                     "/camera/camera_info"]):
            if channel.topic == CAMERA:
                frames -= 1
                if frames < 0:
                    break
            picked.append((schema, channel, message))
    with open(path, "wb") as out:
        writer = Writer(out, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="test")
        ids: dict[tuple[str, int], int] = {}
        schemas: dict[int, int] = {}
        step = picked[-1][2].log_time - picked[0][2].log_time
        for prefix, copies in (("/camera", 1), ("/camera2", repeat)):
            for schema, channel, message in picked:
                topic = prefix + channel.topic[len("/camera"):]
                if (prefix, channel.id) not in ids:
                    if schema.id not in schemas:
                        schemas[schema.id] = writer.register_schema(schema.name, schema.encoding,
                                                                    schema.data)
                    ids[(prefix, channel.id)] = writer.register_channel(
                        topic, channel.message_encoding, schemas[schema.id], channel.metadata)
                for k in range(copies):
                    at = message.log_time + k * step // (len(picked) * copies)
                    writer.add_message(ids[(prefix, channel.id)], at, message.data, at)
        writer.finish()
    return path
