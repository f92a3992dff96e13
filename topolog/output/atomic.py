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
    removed and the error re-raised (an ``OSError`` as :class:`OutputError` naming ``dst``). A
    ``dst`` that exists and is no regular file (``/dev/null``, a pipe), or is a symbolic link
    (``/dev/stdout``), is written through as it is: renamed over, a device would become a plain
    file and a link would be replaced. A path that is no file name or a folder is refused
    (:func:`~topolog.output.targets.check_output`).
    """
    from topolog.output.targets import check_output

    check_output(dst)
    if dst.is_symlink() or (dst.exists() and not dst.is_file()):
        try:
            with open(dst, "wb") as f:
                yield f
        except OSError as error:
            raise OutputError(f"cannot write: {error.strerror or error}", dst) from None
        return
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
