"""When each file of an imported folder was taken: a rate, the file names, or a times file.

``topolog import`` needs a time per frame, because topolog's ``place`` method counts its windows
in seconds. Four sources, one per dataset habit:

``--rate HZ``
    Frame ``i`` (in file-number order) at ``i / HZ`` seconds: folders without times (7-Scenes).
``--times names``
    Each file's name is its time, as in TUM RGB-D (``1305031102.175304.png``: seconds) or EuRoC
    (``1403636579763555584.png``: nanoseconds). A name with a decimal point is in seconds; an
    integer one is taken in the unit (s, ms, us or ns) that makes it a Unix time between 1990
    and 2100, the same unit for every file, so frame numbers (``frame-000012``) are refused
    rather than read as times. When every name holds a date and time instead (phones, wearable
    and time-lapse cameras: ``IMG_20150601_093012.jpg``, ``PXL_20230101_120000123.jpg`` with its
    milliseconds, ``20150601_093012_000.jpg``, ``2015-06-01 09.30.12.jpg``), that is the time,
    read as UTC (only the intervals matter to topolog). Digits after the seconds belong to it
    only when they follow directly or after ``.`` or ``,``: ``_1`` (a phone's burst counter) and
    ``_000`` are not a fraction.
``--times exif``
    Each JPEG's EXIF ``DateTimeOriginal`` (:mod:`topolog.recording.exif`): a photo stream, a
    wearable or a time-lapse camera. A photo without one is left out, with a count.
``--times FILE``
    A text file of times in seconds, fields split by spaces or commas, ``#`` comments and blank
    lines ignored: either ``TIME PATH`` lines (TUM's ``rgb.txt`` and ``depth.txt``; also the four
    columns ``TIME PATH TIME PATH`` of TUM's ``associate.py``; EuRoC's ``data.csv``), each naming
    a file by its path relative to the folder or by its name, or one ``TIME`` per line for the
    colour frames in file-number order (KITTI's ``times.txt``). When every time is an integer
    Unix time in ms, us or ns (EuRoC's nanoseconds), it is read in that unit.

A frame's file number (:func:`file_number`) is the last integer in its name, or the whole name
when it is a decimal number (TUM), or its date and time (in seconds) when it holds one, so a TUM
folder or a phone's photos sort by time even under ``--rate`` (the last integer of
``IMG_20150601_093012.jpg`` is the time of day, which would mix the days of a folder).
"""

from __future__ import annotations

import datetime as dt
import re
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path

from topolog.errors import ParameterError
from topolog.recording.exif import photo_time_ns

_INTEGER = re.compile(r"\d+", re.ASCII)
_DECIMAL_STEM = re.compile(r"\d+\.\d+", re.ASCII)
#: A date and time in a file name: year (1900-2099), month, day, hour, minute, second, each pair
#: of the date and of the time split by one same separator or none, then digits of a fraction
#: appended directly or after "." / ",". Not inside a longer number.
_DATE_TIME = re.compile(
    r"(?<!\d)((?:19|20)\d\d)([-_.]?)(\d\d)\2(\d\d)[-_ T.]?(\d\d)([-_.:]?)(\d\d)\6(\d\d)"
    r"(?:(\d{1,9})|[.,](\d{1,9}))?(?!\d)",
    re.ASCII,
)
_EPOCH = dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)
#: Unix times a file name may stand for, in seconds (1990 to 2100): what picks an integer's unit.
_PLAUSIBLE_S = (631_152_000, 4_102_444_800)
#: Nanoseconds per unit of an integer file name, in the order tried.
_UNITS = {"s": 10**9, "ms": 10**6, "us": 10**3, "ns": 1}
NAMES = "names"
EXIF = "exif"
#: The largest number a times file may hold (Unix nanoseconds are about 2e18).
_LARGEST_TIME = Decimal(10) ** 20


def file_number(path: Path) -> Decimal:
    """Return the number a frame file is sorted by (``-1`` when its name has none).

    The whole stem when it is a decimal number (``1305031102.175304.png``), else the name's last
    integer (``frame-000012.color.jpg`` -> 12).
    """
    if _DECIMAL_STEM.fullmatch(path.stem):
        return Decimal(path.stem)
    stamp = None if path.stem.isdigit() else date_time_ns(path)  # a bare integer is a number
    if stamp is not None:
        return Decimal(stamp) / 10**9
    numbers = _INTEGER.findall(path.name)
    return Decimal(numbers[-1]) if numbers else Decimal(-1)


def date_time_ns(path: Path) -> int | None:
    """Return the date and time a file's name holds, ns since 1970 read as UTC (None: none).

    The last date and time of the name without its suffix (see the module docstring); one that is
    no real date (``20151301_...``), or before 1970, is none.
    """
    matches = list(_DATE_TIME.finditer(path.stem))
    if not matches:
        return None
    year, _, month, day, hour, _, minute, second, appended, separated = matches[-1].groups()
    try:
        when = dt.datetime(int(year), int(month), int(day), int(hour), int(minute), int(second),
                           tzinfo=dt.timezone.utc)
    except ValueError:  # month 13, 31 February, hour 24, ...
        return None
    digits = appended or separated or ""
    fraction = int((digits + "000000000")[:9]) if digits else 0
    seconds = int((when - _EPOCH).total_seconds())
    return seconds * 10**9 + fraction if seconds >= 0 else None


@dataclass(frozen=True)
class FrameTimes:
    """Log times of a folder's files, nanoseconds.

    Attributes
    ----------
    images : dict of Path to int
        Time of each colour frame that has one.
    depths : dict of Path to int or None
        Time of each depth file, or None when depth is paired by file number (``--rate``, or a
        times file without paths).
    """

    images: dict[Path, int]
    depths: dict[Path, int] | None


def rate_times(images: list[Path], rate_hz: float) -> FrameTimes:
    """Frame ``i`` of ``images`` (in order) at ``i / rate_hz`` seconds."""
    period = 1e9 / rate_hz
    return FrameTimes({p: round(i * period) for i, p in enumerate(images)}, None)


def name_times(images: list[Path], depths: list[Path]) -> FrameTimes:
    """Read the times from the file names (see the module docstring).

    Raises
    ------
    ParameterError
        A name without a number, or integer names that are no Unix time in any unit.
    """
    files = images + depths
    stamps = _date_times(files)
    if stamps is not None:
        return FrameTimes({p: stamps[p] for p in images}, {p: stamps[p] for p in depths})
    numbers = {p: file_number(p) for p in files}
    bad = next((p for p, n in numbers.items() if n < 0), None)
    if bad is not None:
        raise ParameterError(f"--times names: {bad.name!r} has no number for a time in its name")
    integers = [n for n in numbers.values() if n == n.to_integral_value()]
    unit = _unix_unit(integers) if integers else _UNITS["s"]
    if unit is None:
        raise ParameterError(
            f"--times names: file names such as {files[0].name!r} are not Unix times in s, ms, "
            "us or ns, nor all dates and times (frame numbers?); give the frame rate with "
            "--rate HZ or the times with --times FILE"
        )
    out: dict[Path, int] = {}
    for path, number in numbers.items():
        scale = unit if number == number.to_integral_value() else _UNITS["s"]
        out[path] = int(number * scale)
    return FrameTimes({p: out[p] for p in images}, {p: out[p] for p in depths})


def _date_times(files: list[Path]) -> dict[Path, int] | None:
    """Return each file's date and time, when every name holds one and the names are not numbers.

    Decimal names (TUM) are seconds, and integer names that are Unix times in one unit (EuRoC)
    are read so: a 19-digit Unix time in ns may also read as a date (``2010101010101010101``).
    """
    if any(_DECIMAL_STEM.fullmatch(p.stem) for p in files):
        return None
    if all(p.stem.isdigit() for p in files) and _unix_unit([Decimal(p.stem) for p in files]):
        return None
    stamps = {p: date_time_ns(p) for p in files}
    found = {p: t for p, t in stamps.items() if t is not None}
    return found if len(found) == len(files) else None


def _unix_unit(numbers: list[Decimal]) -> int | None:
    """Return the unit (ns per unit) that makes every number a plausible Unix time, if any."""
    low, high = min(numbers), max(numbers)
    for scale in _UNITS.values():
        if _PLAUSIBLE_S[0] * 10**9 <= low * scale and high * scale <= _PLAUSIBLE_S[1] * 10**9:
            return scale
    return None


def exif_times(images: list[Path]) -> FrameTimes:
    """Read each photo's EXIF time; photos without one get none (depth pairs by file number)."""
    found = {p: t for p in images if (t := photo_time_ns(p)) is not None}
    return FrameTimes(found, None)


def file_times(path: Path, folder: Path, images: list[Path], depths: list[Path]) -> FrameTimes:
    """Read the times from a text file (see the module docstring).

    Raises
    ------
    ParameterError
        The file cannot be read, a line is not ``TIME [PATH [TIME PATH]]``, a time is not a
        finite non-negative number, or a file without paths has another count than the frames.
    """
    try:
        text = path.read_text(encoding="utf-8-sig", errors="replace")  # (a BOM is no time)
    except OSError as error:
        raise ParameterError(f"cannot read times: {error.strerror}", path) from None
    bare: list[Decimal] = []
    named: dict[str, Decimal] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split("#", 1)[0].replace(",", " ").split()
        if not fields:
            continue
        if len(fields) not in (1, 2, 4):
            raise ParameterError(f"line {number} is not 'TIME', 'TIME PATH' or "
                                 "'TIME PATH TIME PATH'", path)
        pairs = list(zip(fields[::2], fields[1::2], strict=False)) if len(fields) > 1 else []
        if not pairs:
            bare.append(_time(fields[0], path, number))
        for time, name in pairs:
            named[name] = _time(time, path, number)
    values = bare + list(named.values())
    # Seconds, unless every time is an integer Unix time in a finer unit (EuRoC's data.csv: ns).
    unit = _unix_unit(values) if values and all(
        v == v.to_integral_value() for v in values) else None
    unit = _UNITS["s"] if unit is None else unit
    if bare and named:
        raise ParameterError("mixes 'TIME' lines with 'TIME PATH' lines", path)
    if bare:
        if len(bare) != len(images):
            raise ParameterError(f"holds {len(bare)} times for {len(images)} frames", path)
        return FrameTimes({p: int(t * unit) for p, t in zip(images, bare, strict=True)}, None)

    def lookup(file: Path) -> int | None:
        relative = file.relative_to(folder).as_posix()
        time = named.get(relative, named.get(file.name))
        return None if time is None else int(time * unit)

    image_times = {p: t for p in images if (t := lookup(p)) is not None}
    depth_times = {p: t for p in depths if (t := lookup(p)) is not None}
    # A file that times no depth file leaves depth to pair by file number.
    return FrameTimes(image_times, depth_times or None)


def _time(text: str, path: Path, line: int) -> Decimal:
    """Parse one time of a times file (a finite, non-negative number)."""
    try:
        value = Decimal(text)
    except InvalidOperation:
        raise ParameterError(f"line {line}: {text[:40]!r} is not a time in seconds", path) from None
    # Above 1e20 no unit gives a time before the year 5000 (and Decimal would overflow scaling).
    if not value.is_finite() or value < 0 or value > _LARGEST_TIME:
        raise ParameterError(f"line {line}: {text[:40]!r} is not a time in seconds", path)
    return value
