"""The bad-input corpus, input half (issue 11): the real command line on every kind of bad input.

The kinds are those the fuzz harness found in reading, decoding, parameters and the command line.

Each case builds its input here (small; ``tests/recording/hostile.py``), runs ``topolog`` in a
subprocess under a time budget, and checks the exit code, that stderr holds exactly one line that is
not a log line (the error, naming the file) and no traceback, that warnings stay few (collapsed),
and that a refused input keeps its bytes. Cases the reader survives (a skipped frame, a skipped
chunk) must annotate and lose nothing.

The fuzz catalogue case each one comes from is in its id (``bench/fuzz.py --seed 1 --only N``).
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.writer import CompressionType

from tests.corpus.runner import Outcome, assert_nothing_lost, messages, run
from tests.paths import FIXTURES
from tests.recording import hostile as H

#: seconds one case may take (a hang fails the case, not the suite)
BUDGET_S = 60.0
_LOG_LINE = re.compile(r"^topolog: (WARNING|INFO|DEBUG): ")
_WARNING_LINE = re.compile(r"^topolog: WARNING: ")


def _sha(path: Path) -> str:
    """Return a digest of a file's (or folder's) bytes.

    A sparse file is read through its data extents only (``SEEK_DATA`` / ``SEEK_HOLE``): the
    digest covers each extent's offset and bytes and the size, so writing anywhere, a hole
    included, changes it; hashing the GiB hole of the zeros cases byte by byte took 6 s a time.
    """
    h = hashlib.sha256()
    if path.is_dir():
        for p in sorted(path.rglob("*")):
            if p.is_file():
                h.update(p.name.encode() + p.read_bytes())
        return h.hexdigest()
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        h.update(str(size).encode())
        at = 0
        while at < size:
            try:
                start = os.lseek(f.fileno(), at, os.SEEK_DATA)
                end = os.lseek(f.fileno(), start, os.SEEK_HOLE)
            except OSError as error:
                if error.errno == errno.ENXIO:  # only a hole after ``at``
                    break
                start, end = at, size  # no hole support here: read it all
            except AttributeError:  # no SEEK_DATA on this platform
                start, end = at, size
            if start >= size:
                break
            h.update(b"@%d:" % start)
            f.seek(start)
            while f.tell() < end and (block := f.read(min(1 << 20, end - f.tell()))):
                h.update(block)
            at = end
    return h.hexdigest()


def _errors(outcome: Outcome) -> list[str]:
    return [line for line in outcome.error_lines if not _LOG_LINE.match(line)]


def _warnings(outcome: Outcome) -> list[str]:
    return [line for line in outcome.error_lines if _WARNING_LINE.match(line)]


def assert_refused(outcome: Outcome, name: str | Path, *, warnings: int = 0) -> None:
    """Assert exit 2, one error line naming ``name`` (log lines aside) and no traceback.

    At most ``warnings`` warning lines are allowed (per-frame warnings collapse).
    """
    assert not outcome.traceback, outcome.stderr[-3000:]
    assert outcome.exit_code == 2, (outcome.exit_code, outcome.stderr[-3000:])
    errors = _errors(outcome)
    assert len(errors) == 1, outcome.error_lines
    assert Path(name).name in errors[0], errors
    assert len(errors[0]) < 400, errors[0]  # no pasted binary
    assert len(_warnings(outcome)) <= warnings, outcome.error_lines


def assert_ran(outcome: Outcome, *, warnings: int = 0) -> dict[str, object]:
    """Exit 0, no traceback, no error line, at most ``warnings`` warning lines; the JSON summary."""
    assert not outcome.traceback, outcome.stderr[-3000:]
    assert outcome.exit_code == 0, (outcome.exit_code, outcome.stderr[-3000:])
    assert not _errors(outcome), outcome.error_lines
    assert len(_warnings(outcome)) <= warnings, outcome.error_lines
    return json.loads(outcome.stdout) if outcome.stdout.lstrip().startswith("{") else {}


def _totals(summary: dict[str, object]) -> dict[str, int]:
    return summary["totals"]  # type: ignore[return-value]


# ------------------------------------------------------------------------------------ inputs
def _log(tmp: Path, name: str, data: bytes) -> Path:
    path = tmp / name
    path.write_bytes(data)
    return path


def _frames(n: int = 12, bad: dict[int, H.Message] | None = None) -> list[H.Message]:
    msgs = [H.compressed(i) for i in range(n)]
    for i, m in (bad or {}).items():
        msgs[i] = m
    return msgs


def _all(lie: Callable[[int], H.Message], n: int = 12) -> list[H.Message]:
    return [lie(i) for i in range(n)]


def _raw_rgb(i: int, width: int, height: int = 48) -> H.Message:
    return H.raw(i, "rgb8", width, height, 3 * 64, bytes(3 * 64 * 48))


def _json_raw_log(width_text: str) -> bytes:
    """foxglove.RawImage in JSON whose width is written as ``width_text`` (1e400, ...)."""
    import base64
    import io

    from mcap.writer import Writer

    out = io.BytesIO()
    w = Writer(out)
    w.start()
    sid = w.register_schema("foxglove.RawImage", "jsonschema", b'{"type": "object"}')
    cid = w.register_channel("/camera/image", "json", sid)
    for i in range(8):
        t = H.T0 + i * H.DT
        body = json.dumps({"timestamp": {"sec": t // 10**9, "nsec": t % 10**9},
                           "frame_id": "cam", "width": "@W@", "height": 48,
                           "encoding": "rgb8", "step": 192,
                           "data": base64.b64encode(bytes(192 * 48)).decode()})
        w.add_message(cid, t, body.replace('"@W@"', width_text).encode(), t)
    w.finish()
    return out.getvalue()


def _all_chunks_corrupt(tmp: Path) -> Path:
    msgs = [m for i in range(10) for m in (H.compressed(i), H.depth16(i))]
    data = bytearray(H.build(msgs, compression=CompressionType.NONE))
    for off, op, length in H.records(bytes(data)):
        if op == 0x06:  # every chunk's records zeroed (its CRC now fails)
            data[off + 9 + 52 : off + 9 + length] = bytes(length - 52)
    return _log(tmp, "dead_chunks.mcap", bytes(data))


def _chunk_cut_inside(tmp: Path) -> Path:
    # case 254: in a log without summary, a chunk whose last record runs past the chunk's end
    data = bytearray(H.build(_frames(30), summary=False, compression=CompressionType.NONE))
    off = [o for o, op, _ in H.records(bytes(data)) if op == 0x06][1]
    _, _, usize, _, clen = struct.unpack_from("<QQQII", data, off + 9)
    body = off + 9 + 32 + clen + 8
    pos = last = 0
    while pos + 9 <= usize:
        last = pos
        pos += 9 + struct.unpack_from("<Q", data, body + pos + 1)[0]
    struct.pack_into("<Q", data, body + last + 1, usize)
    struct.pack_into("<I", data, off + 9 + 24, 0)  # CRC 0: as if recomputed
    return _log(tmp, "cut_inside.mcap", bytes(data))


def _unchunked_edit(name: str, opcode: int, edit: Callable[[bytearray, int], None]) -> Callable[
        [Path], Path]:
    def make(tmp: Path) -> Path:
        data = bytearray(H.build(_frames(10), chunked=False, summary=False))
        off, _ = H.first(bytes(data), opcode)
        edit(data, off)
        return _log(tmp, name, bytes(data))
    return make


def _zeros_after_magic(tmp: Path) -> Path:
    # cases 322/430: a GiB of zeros after the magic (sparse: nothing written to disk)
    data = H.build(_frames(10), chunked=False, summary=False)
    path = tmp / "zeros.mcap"
    with open(path, "wb") as f:
        f.write(data[:8])
        f.truncate(8 + (1 << 30))
        f.seek(8 + (1 << 30))
        f.write(data[8:])
    return path


def _magic_then_zeros(tmp: Path) -> Path:
    path = tmp / "magic_zeros.mcap"
    with open(path, "wb") as f:
        f.write(b"\x89MCAP0\r\n")
        f.truncate(8 + (1 << 30))
    return path


def _fifo(tmp: Path) -> Path:
    path = tmp / "log.mcap"
    os.mkfifo(path)
    return path


def _copy(fixture: Path, name: str) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        target = tmp / name
        shutil.copy(fixture, target)
        return target
    return make


def _pad_ten_years(tmp: Path) -> Path:
    ten_years = 10 * 365 * 24 * 3600 * 10**9
    msgs = _frames(6) + [H.Message(m.topic, m.log_time + ten_years, m.kind, m.data)
                         for m in (H.compressed(i) for i in range(6, 12))]
    return _log(tmp, "gap.mcap", H.build(msgs))


def _good(tmp: Path) -> Path:
    return _log(tmp, "good.mcap", H.build(_frames(12)))


def _sof(i: int) -> H.Message:
    return H.compressed(i, H.with_sof_size(H.jpeg(i), 10_000, 10_000))


def _png_huge(i: int) -> H.Message:
    import zlib

    head = b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR"
    head += struct.pack(">IIBBBBB", 100000, 100000, 8, 2, 0, 0, 0)
    return H.compressed(i, head + struct.pack(">I", zlib.crc32(head[12:29])), fmt="png")


# ------------------------------------------------------------------------------------ refused
# (case id, input, extra arguments, warnings allowed)
REFUSED: list[tuple[str, Callable[[Path], Path], list[str], int]] = [
    # every frame corrupt: exit 2, nothing written, warnings collapsed (cases 14, 76, 120, 1422)
    ("14-half-jpeg-every-frame",
     lambda t: _log(t, "half.mcap", H.build(_all(lambda i: H.compressed(i, H.jpeg(i)[:200]),
                                                 40))), [], 3),
    ("76-sof-0x0-every-frame",
     lambda t: _log(t, "sof0.mcap", H.build(_all(lambda i: H.compressed(
         i, H.with_sof_size(H.jpeg(i), 0, 0))))), [], 3),
    ("202-empty-payload-every-frame",
     lambda t: _log(t, "empty.mcap", H.build(_all(lambda i: H.compressed(i, b"")))), [], 3),
    # a header whose size its bytes cannot hold, in every frame (cases 485, 1163)
    ("485-sof-10000x10000-every-frame",
     lambda t: _log(t, "sof.mcap", H.build(_all(_sof))), [], 3),
    ("1163-png-header-huge-every-frame",
     lambda t: _log(t, "png.mcap", H.build(_all(_png_huge))), [], 3),
    # raw widths no buffer can hold (cases 873, 1031)
    ("873-width-2^32-1-every-frame",
     lambda t: _log(t, "wide.mcap", H.build(_all(lambda i: _raw_rgb(i, 0xFFFFFFFF)))), [], 3),
    ("1031-json-width-1e400-every-frame",
     lambda t: _log(t, "json.mcap", _json_raw_log("1e400")), [], 3),
    # every chunk corrupt: the depth stream is not a camera; nothing written (cases 53, 170, 1598)
    ("53-every-chunk-corrupt", _all_chunks_corrupt, [], 16),
    # a 20,000-character format string: the error stays one short line
    ("format-long-every-frame",
     lambda t: _log(t, "fmt.mcap", H.build(_all(lambda i: H.compressed(i, fmt="jpeg" * 5000)))),
     [], 2),
    # no channel left after an unreadable channel record (case 1661)
    ("1661-channel-record-overrun",
     _unchunked_edit("chan.mcap", 0x04, lambda d, o: struct.pack_into("<I", d, o + 13, 2**32 - 1)),
     [], 3),
    # schema name not UTF-8: the topic's type is unknown, no image stream (case 1906)
    ("1906-schema-not-utf8",
     _unchunked_edit("schema.mcap", 0x03, lambda d, o: d.__setitem__(o + 15, 0xFF)), [], 3),
    # nothing but zeros after the magic: fast, one line (case 322)
    ("322-magic-then-1GiB-of-zeros", _magic_then_zeros, [], 3),
    # a FIFO named .mcap: refused from its stat, never opened (case 213)
    ("213-fifo", _fifo, [], 0),
]


@pytest.mark.parametrize(("case", "make", "args", "warnings"), REFUSED,
                         ids=[c[0] for c in REFUSED])
def test_refused_in_one_line_and_nothing_written(
    tmp_path: Path, case: str, make: Callable[[Path], Path], args: list[str], warnings: int
) -> None:
    path = make(tmp_path)
    before = _sha(path) if path.is_file() else None
    outcome = run("annotate", path.name, "--no-progress", "--json", *args, cwd=tmp_path,
                  timeout=BUDGET_S)
    assert_refused(outcome, path.name, warnings=warnings)
    assert outcome.seconds < BUDGET_S
    if before is not None:
        assert _sha(path) == before  # the input keeps its bytes
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # nothing else written


# parameters: bounded or refused before the log is opened, the error naming the parameter, not
# the log (cases 518, 128, 488, 906): (case id, arguments, what the error names)
REFUSED_PARAMETERS: list[tuple[str, list[str], str]] = [
    ("518-harmonics=-3", ["--param", "bubble.harmonics=-3"], "harmonics"),
    ("harmonics=0", ["--param", "harmonics=0"], "harmonics"),
    ("128-kalman.window=1e6", ["--param", "kalman.window=1000000"], "window"),
    ("488-gist.size=[20000,40000]", ["--param", "gist.size=[20000,40000]"], "GIST working size"),
    ("906-bubble.grid=[4000,8000]", ["--param", "bubble.grid=[4000,8000]"], "bubble grid"),
    ("kalman.min_dimensions=100", ["--param", "kalman.min_dimensions=100"], "min_dimensions"),
    ("place.trim_dimensions=18", ["--param", "place.trim_dimensions=18"], "trim_dimensions"),
    ("speed-nan-without-realtime", ["--speed", "nan"], "--speed"),
    # options of a mode not asked for were ignored without a word (README walkthrough)
    ("speed-without-realtime", ["--speed", "2"], "--speed paces a real-time run"),
    ("port-without-live", ["--realtime", "--port", "9000"], "--port is an option of a live run"),
    ("drop-when-late-without-live", ["--drop-when-late"], "--drop-when-late is an option"),
]


@pytest.mark.parametrize(("case", "args", "names"), REFUSED_PARAMETERS,
                         ids=[c[0] for c in REFUSED_PARAMETERS])
def test_bad_parameters_are_refused_before_the_log_is_opened(
    tmp_path: Path, case: str, args: list[str], names: str
) -> None:
    path = _good(tmp_path)
    before = _sha(path)
    outcome = run("annotate", path.name, "--no-progress", "--json", *args, cwd=tmp_path,
                  timeout=BUDGET_S)
    assert_refused(outcome, names)
    assert _sha(path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # nothing else written


def test_every_chunk_corrupt_says_no_stream_could_be_read(tmp_path: Path) -> None:
    path = _all_chunks_corrupt(tmp_path)
    outcome = run("annotate", path.name, "--no-progress", cwd=tmp_path, timeout=BUDGET_S)
    (error,) = _errors(outcome)
    assert "no image stream topolog can decode" in error
    assert H.DEPTH in error and "could be read" in error  # unknown: not taken for a camera


def test_every_frame_corrupt_collapses_its_warnings(tmp_path: Path) -> None:
    msgs = _all(lambda i: H.compressed(i, H.jpeg(i)[:200]), 41)
    path = _log(tmp_path, "cut.mcap", H.build(msgs))
    outcome = run("annotate", path.name, "--no-progress", cwd=tmp_path, timeout=BUDGET_S)
    assert_refused(outcome, path.name, warnings=3)
    text = outcome.stderr
    assert "skipping frame 0" in text and f"... 40 more frames of {H.IMAGE} skipped" in text
    assert "none of its frames could be decoded" in text


def test_usage_errors_are_one_line(tmp_path: Path) -> None:
    # case 1686: evaluate given an option it does not have printed click's 5-line usage box
    path = _good(tmp_path)
    for args in (["evaluate", path.name, "--realtime"], ["annotate"], ["annotate", path.name,
                 "--speed", "fast"], ["no-such-command"]):
        outcome = run(*args, cwd=tmp_path, timeout=BUDGET_S)
        assert outcome.exit_code == 2 and not outcome.traceback, outcome.stderr
        (line,) = outcome.error_lines
        assert line.startswith("topolog: ") and "--help" in line


def test_truth_folder_says_what_to_pass(tmp_path: Path) -> None:
    path = _good(tmp_path)
    folder = tmp_path / "truths"
    folder.mkdir()
    outcome = run("evaluate", path.name, "--truth", "truths", cwd=tmp_path, timeout=BUDGET_S)
    assert_refused(outcome, "truths")
    assert "CSV" in outcome.stderr and "topolog.evaluation" not in outcome.stderr


# ------------------------------------------------------------------------------------ survived
def test_one_empty_frame_is_skipped_and_nothing_lost(tmp_path: Path) -> None:
    # case 202: one 0-byte payload aborted annotate with a cv2 traceback
    path = _log(tmp_path, "one_empty.mcap", H.build(_frames(12, {4: H.compressed(4, b"")})))
    before = messages(path)
    outcome = run("annotate", path.name, "--no-progress", "--json", cwd=tmp_path,
                  timeout=BUDGET_S)
    totals = _totals(assert_ran(outcome, warnings=2))
    assert totals["frames"] == 11 and totals["frames_skipped"] == 1
    assert_nothing_lost(before, path)


def test_one_odd_width_yuv_frame_is_skipped(tmp_path: Path) -> None:
    # case 460
    raw = [H.raw(i, "rgb8", 64, 48, 192, bytes(192 * 48)) for i in range(8)]
    raw[3] = H.raw(3, "yuv422", 63, 48, 126, bytes(126 * 48))
    path = _log(tmp_path, "yuv.mcap", H.build(raw))
    outcome = run("annotate", path.name, "--no-progress", "--json", "--output", "out.mcap",
                  cwd=tmp_path, timeout=BUDGET_S)
    assert _totals(assert_ran(outcome, warnings=2))["frames_skipped"] == 1


def test_a_chunk_cut_short_inside_is_skipped(tmp_path: Path) -> None:
    # case 254
    path = _chunk_cut_inside(tmp_path)
    before = _sha(path)
    outcome = run("annotate", path.name, "--no-progress", "--json", "--output", "out.mcap",
                  cwd=tmp_path, timeout=BUDGET_S)
    totals = _totals(assert_ran(outcome, warnings=4))
    assert 0 < totals["frames"] < 30
    assert "corrupt chunk at offset" in outcome.stderr and _sha(path) == before


def test_a_message_record_of_length_zero_is_skipped(tmp_path: Path) -> None:
    # case 1288: struct.error in the scan
    def edit(data: bytearray, _: int) -> None:
        last = [o for o, op, _ in H.records(bytes(data)) if op == 0x05][-1]
        struct.pack_into("<Q", data, last + 1, 0)

    path = _unchunked_edit("msg0.mcap", 0x05, edit)(tmp_path)
    outcome = run("info", path.name, cwd=tmp_path, timeout=BUDGET_S)
    assert_ran(outcome, warnings=3)
    assert H.IMAGE in outcome.stdout


def test_a_gigabyte_of_zeros_inside_is_skipped_fast(tmp_path: Path) -> None:
    # case 430: 6+ CPU minutes before
    path = _zeros_after_magic(tmp_path)
    outcome = run("info", path.name, cwd=tmp_path, timeout=BUDGET_S)
    assert_ran(outcome, warnings=2)
    assert H.IMAGE in outcome.stdout and " 10 " in outcome.stdout  # all 10 frames found


def test_absurd_frames_are_skipped_without_the_memory(tmp_path: Path) -> None:
    # cases 70 and 1845: a 4.8 KB JPEG claiming 10000x10000 decoded to 100 Mpx (1.8 GB peak)
    path = _log(tmp_path, "sof_some.mcap", H.build(_frames(12, {i: _sof(i) for i in (2, 5, 9)})))
    outcome, peak_mb = _run_measured(["annotate", path.name, "--no-progress", "--json",
                                      "--output", "out.mcap"], tmp_path)
    totals = _totals(assert_ran(outcome, warnings=2))
    assert totals["frames"] == 9 and totals["frames_skipped"] == 3
    assert peak_mb < 700, peak_mb  # the 100 Mpx frames are never allocated (1.8 GB before)


def test_a_ten_year_gap_in_real_time_is_cut(tmp_path: Path) -> None:
    # case 751: --realtime --speed 1000 across a 10-year gap slept 3.65 days (or overflowed)
    path = _pad_ten_years(tmp_path)
    outcome = run("annotate", path.name, "--no-progress", "--json", "--realtime", "--speed",
                  "1000", "--method", "gist", "--output", "out.mcap", cwd=tmp_path,
                  timeout=BUDGET_S)
    summary = assert_ran(outcome)
    (stream,) = summary["streams"]  # type: ignore[misc]
    assert stream["realtime"]["gaps_cut"] == 1


def test_a_ros1_bag_named_mcap_is_read_by_content(tmp_path: Path) -> None:
    # ros1_as_mcap: 'File magic is invalid.'
    path = _copy(FIXTURES / "real" / "ctu" / "raw.bag", "spot.mcap")(tmp_path)
    outcome = run("info", path.name, cwd=tmp_path, timeout=BUDGET_S)
    assert_ran(outcome)
    assert "/spot/camera/hand_color/image" in outcome.stdout


def test_a_depth_only_bag_annotates_with_bubble_space(tmp_path: Path) -> None:
    # the Spot depth-only bag: "has no image stream to annotate" before
    path = _copy(FIXTURES / "real" / "ctu" / "compressedDepth.bag", "depth.bag")(tmp_path)
    before = _sha(path)
    outcome = run("annotate", path.name, "--no-progress", "--json", cwd=tmp_path,
                  timeout=BUDGET_S)
    summary = assert_ran(outcome, warnings=0)
    (stream,) = summary["streams"]  # type: ignore[misc]
    assert stream["frames"] == 1 and set(stream["methods"]) == {"bubble"}
    assert _sha(path) == before and (tmp_path / "depth.topolog.mcap").is_file()


# ------------------------------------------------------------------------------------ helpers
def _run_measured(args: list[str], cwd: Path) -> tuple[Outcome, float]:
    """Do what :func:`run` does, also returning the run's peak resident memory in MB.

    A helper process runs it as its only child, so ``RUSAGE_CHILDREN`` is that run's alone.
    """
    code = (
        "import json, resource, subprocess, sys\n"
        "p = subprocess.run([sys.executable, '-m', 'topolog', *sys.argv[1:]], "
        "capture_output=True, text=True)\n"
        "peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024\n"
        "print(json.dumps([p.returncode, p.stdout, p.stderr, peak]))\n"
    )
    started = time.monotonic()
    try:
        done = subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, capture_output=True,
                              text=True, timeout=BUDGET_S, check=True,
                              env={**os.environ, "COLUMNS": "200"})
    except subprocess.TimeoutExpired:
        raise AssertionError(f"topolog {' '.join(args)} hung past {BUDGET_S} s") from None
    rc, out, err, peak = json.loads(done.stdout)
    return Outcome(rc, out, err, time.monotonic() - started), float(peak)
