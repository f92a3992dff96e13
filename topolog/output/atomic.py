"""Write a file under a temporary name and rename it into place only when complete."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from topolog.errors import OutputError


@contextlib.contextmanager
def atomic_output(dst: Path) -> Iterator[BinaryIO]:
    """Open ``<dst>.tmp`` for writing; on success fsync and rename it to ``dst``.

    A failure (or a crash) never leaves a half-written file under ``dst``: the temporary file is
    removed and the error re-raised (an ``OSError`` as :class:`OutputError` naming ``dst``).
    """
    tmp = dst.with_name(dst.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, dst)
    except OSError as error:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OutputError(f"cannot write: {error.strerror or error}", dst) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
