"""RemoteFile failures: a full local disk costs only the keeping; a failed transfer is an error."""

from __future__ import annotations

import errno
from pathlib import Path
from typing import Any

import pytest

from tests.remote.conftest import S3
from tests.remote.logs import two_camera_log
from topolog.errors import RecordingError
from topolog.recording import remote
from topolog.recording.remote import DIRECT_BYTES, RemoteFile


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return two_camera_log(tmp_path_factory.mktemp("logs") / "run.mcap", frames=40, repeat=4)


def uploaded(s3: S3, log: Path) -> str:
    s3.fs.put_file(str(log), f"{s3.bucket}/run.mcap")
    return s3.url("run.mcap")


def test_a_full_local_disk_still_reads_every_byte(s3: S3, log: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    def full(self: Any, start: int, data: bytes) -> None:
        raise remote._KeepFailed from OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(remote._Fetched, "put", full)
    want = log.read_bytes()[: 3 * DIRECT_BYTES]
    with RemoteFile(uploaded(s3, log)) as handle:
        assert handle.read(len(want)) == want
        handle.seek(0)
        assert handle.read(len(want)) == want  # nothing kept: fetched again, still right
        assert handle.fetched >= 2 * len(want)


def test_a_failed_transfer_is_an_error_and_is_not_tried_twice(s3: S3, log: Path) -> None:
    with RemoteFile(uploaded(s3, log)) as handle:
        calls = []

        def broken(start: int, end: int) -> bytes:
            calls.append((start, end))
            raise ConnectionResetError(errno.ECONNRESET, "Connection reset by peer")

        handle._fetch = broken
        with pytest.raises(RecordingError, match="cannot read .*Connection reset"):
            handle.read(3 * DIRECT_BYTES)
        assert len(calls) == 1


def test_a_size_that_cannot_be_read_closes_the_handle(s3: S3, log: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    closed = []
    url = uploaded(s3, log)
    fs, _ = remote.filesystem(url)
    real_open = type(fs).open

    class NoSize:
        def __init__(self, inner: Any) -> None:
            self.inner = inner

        @property
        def size(self) -> int:
            raise PermissionError(errno.EACCES, "Access Denied")

        def close(self) -> None:
            closed.append(True)
            self.inner.close()

    monkeypatch.setattr(type(fs), "open", lambda *a, **k: NoSize(real_open(*a, **k)))
    with pytest.raises(RecordingError, match="cannot open"):
        RemoteFile(url)
    assert closed == [True]
