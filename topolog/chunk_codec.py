"""Decompression of MCAP chunks, bounded and checked: one rule for reading and for copying.

The reader (:mod:`topolog.recording.mcap`) and the copy and append checks
(:mod:`topolog.output.mcap_scan`) must take the same chunks as sound: a chunk the reader reads
and the copy called corrupt would be left out of a copy.
"""

from __future__ import annotations

import lz4.frame
import zstandard

#: A chunk claiming to decompress to more than this is corrupt (bounded decompression).
MAX_CHUNK_BYTES = 1 << 31


class ChunkDecodeError(ValueError):
    """A chunk's records cannot be decompressed as it claims; the message says why."""


def decompress_chunk(compression: str, data: bytes, size: int) -> bytes:
    """Decompress the records of a chunk (sizes are checked, never trusted).

    Parameters
    ----------
    compression : str
        ``"zstd"``, ``"lz4"`` or ``""`` (none).
    data : bytes
        The chunk's compressed records.
    size : int
        The uncompressed size the chunk claims.

    Returns
    -------
    bytes
        The records: at most ``size`` bytes. Fewer is read, as @mcap/core (Foxglove's reader)
        reads it: it decompresses into the claimed size and reads what the records hold, and
        their CRC, when there is one, still checks them.

    Raises
    ------
    ChunkDecodeError
        The size is too large or wrong, the compression unknown, or the data undecodable.
    """
    if size > MAX_CHUNK_BYTES:
        raise ChunkDecodeError(f"claims {size} bytes uncompressed")
    try:
        if compression == "zstd":
            declared = zstandard.frame_content_size(data)
            if declared > size:
                raise ChunkDecodeError(f"its zstd frame declares {declared} bytes, not {size}")
            out = bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
        elif compression == "lz4":
            out = bytes(lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size))
        elif compression == "":
            out = bytes(data)
        else:
            raise ChunkDecodeError(f"uses unknown compression {compression!r}")
    except ChunkDecodeError:
        raise
    except (zstandard.ZstdError, RuntimeError, ValueError) as error:
        raise ChunkDecodeError(f"does not decompress ({error})") from None
    if len(out) > size:
        raise ChunkDecodeError(f"decompresses to {len(out)} bytes, not the {size} it claims")
    return out
