"""A recording: streams, frames (with depth pairing and a decode thread pool), and raw messages."""

from __future__ import annotations

import functools
import logging
import threading
from collections import deque
from collections.abc import Callable, Collection, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from topolog.camera import CameraModel
from topolog.errors import DecodeError, RecordingError
from topolog.recording import images, video, wire
from topolog.recording.frames import Frame, StreamInfo
from topolog.recording.pairing import pair_camera_info, pair_depth
from topolog.recording.quote import quoted
from topolog.recording.source import Source
from topolog.recording.stats import ReadStats, SkippedFrame

log = logging.getLogger(__name__)

#: An image waits at most this long (log time) for its depth partner before it is emitted unpaired.
_PAIR_HORIZON_NS = 1_000_000_000
#: Messages inspected per stream by :meth:`Recording.streams` to find its encoding and size: the
#: first that parses, is supported and whose size is plausible sets them.
_PEEK = 3
#: How far before a video frame :meth:`Recording.frame_at` starts decoding, to meet the keyframe
#: it depends on (cameras and recorders send one every few seconds at most).
VIDEO_LOOKBACK_NS = 10_000_000_000
#: Messages of a video stream :meth:`Recording.streams` decodes to find its first picture's size.
_PEEK_VIDEO = 300
#: Messages known lost (in corrupt chunks) :meth:`Recording.streams` passes over before it calls a
#: stream unreadable.
_PEEK_LOST = 1000
#: A compressed frame whose header claims more than this many times the pixels of its stream's
#: frames is corrupt (skipped before anything is allocated for it): a camera does not grow its
#: frames 4x between two messages, a damaged or lying header does. The stream's size is that of
#: its first plausible message (``StreamInfo.width``, ``height``), else of its first decoded frame.
MAX_SIZE_JUMP = 4
#: ... unless this many frames in a row claim the same larger size: then the camera really changed
#: resolution, and that size becomes the stream's (the refused frames stay counted as skipped).
ADOPT_AFTER = 5

_parse_format = functools.lru_cache(maxsize=128)(images.parse_format)


def _key(stamp: int, log_time: int) -> int:
    # An unset header stamp (0, or none at all) would pair every image with the first depth frame.
    return stamp if stamp > 0 else log_time


def _supported(fields: wire.ImageFields) -> tuple[bool, bool, str]:
    """``(supported, is_depth, reason)`` of an image message's encoding."""
    if fields.kind == wire.VIDEO:
        reason = video.unsupported_reason(fields.encoding)
        return not reason, False, reason
    if fields.kind == wire.RAW:
        ok = images.is_supported_raw(fields.encoding)
        return ok, fields.encoding in images.DEPTH_ENCODINGS, (
            "" if ok else f"unsupported encoding {quoted(fields.encoding)}")
    fmt = _parse_format(fields.encoding)
    return fmt.supported, fmt.is_depth, "" if fmt.supported else (
        f"unsupported compressed format {quoted(fields.encoding)}")


def _payload(fields: wire.ImageFields) -> memoryview:
    """Cut the JPEG/PNG bytes out of a compressed message (after compressedDepth's 12-byte header).

    Parameters
    ----------
    fields : wire.ImageFields
        The parsed compressed-image message.

    Returns
    -------
    memoryview
        The image payload.
    """
    if _parse_format(fields.encoding).codec == "compressedDepth":
        return fields.data[12:]
    return fields.data


def _size(fields: wire.ImageFields) -> tuple[int, int]:
    """``(width, height)`` of an image message; raises :class:`DecodeError` when absurd.

    ``(0, 0)`` when the message does not say (a video frame: its size is in its stream's
    parameter sets).
    """
    if fields.kind == wire.RAW:
        return fields.width, fields.height
    if fields.kind == wire.VIDEO:
        return 0, 0
    return images.check_header(_payload(fields)) or (0, 0)


class _SizeGuard:
    """Refuse, before decoding, a compressed frame far larger than its stream's frames.

    The limits are :data:`MAX_SIZE_JUMP` and :data:`ADOPT_AFTER`. Raw frames carry their pixels
    in the message: their size is checked against their data instead (:func:`images.decode_raw`).
    """

    def __init__(self, width: int, height: int) -> None:
        self.size = (width, height)
        self.pixels = width * height
        self._claimed: tuple[int, int] | None = None
        self._times = 0
        self._lock = threading.Lock()

    def check(self, fields: wire.ImageFields) -> None:
        if fields.kind != wire.COMPRESSED:  # a video frame's size is known once decoded
            return
        claimed = images.compressed_size(_payload(fields))
        if claimed is None:
            return
        with self._lock:
            if not self.pixels or claimed[0] * claimed[1] <= MAX_SIZE_JUMP * self.pixels:
                self._claimed, self._times = None, 0
                return
            self._times = self._times + 1 if claimed == self._claimed else 1
            self._claimed = claimed
            if self._times >= ADOPT_AFTER:
                self.size, self.pixels = claimed, claimed[0] * claimed[1]
                self._claimed, self._times = None, 0
                return
            width, height = self.size
        raise DecodeError(
            f"header claims {claimed[0]}x{claimed[1]} pixels, over {MAX_SIZE_JUMP}x the "
            f"{width}x{height} of the stream's frames"
        )

    def decoded(self, fields: wire.ImageFields) -> None:
        """Note a decoded frame: its size becomes the stream's when none was known."""
        if self.pixels or fields.kind != wire.COMPRESSED:
            return
        size = images.compressed_size(_payload(fields))
        if size is not None:
            with self._lock:
                if not self.pixels:
                    self.size, self.pixels = size, size[0] * size[1]


class _Warnings:
    """Collapse the per-frame warnings of one stream.

    The first of each kind is logged as it happens, the others are counted and reported in one
    line when the stream ends.
    """

    #: kind -> what the summary line says happened to the other frames
    SUMMARY = {
        "corrupt": "frames of {topic} skipped as corrupt",
        "malformed": "malformed messages of {topic} skipped",
        "depth": "frames of {topic} yielded without their corrupt depth",
        "depth_malformed": "malformed depth messages of {topic} skipped",
        "camera_info": "malformed CameraInfo messages of {topic} skipped",
    }

    def __init__(self, path: Path | str, topic: str, *, quiet: bool = False) -> None:
        self.path, self.topic = path, topic
        self.quiet = quiet  # count only
        self.counts: dict[str, int] = {}

    def warn(self, kind: str, message: str, *args: object) -> None:
        n = self.counts.get(kind, 0)
        self.counts[kind] = n + 1
        if n == 0 and not self.quiet:
            log.warning(message, *args)

    def flush(self) -> None:
        for kind, n in self.counts.items():
            if n > 1 and not self.quiet:
                what = self.SUMMARY[kind].format(topic=self.topic)
                log.warning("%s: ... %d more %s", self.path, n - 1, what)
        self.counts.clear()


def _decode(fields: wire.ImageFields, reduce: int, gray: bool = False) -> images.Decoded:
    if fields.kind == wire.RAW:
        return images.decode_raw(fields.encoding, fields.width, fields.height, fields.step,
                                 fields.is_bigendian, fields.data, reduce=reduce, gray=gray)
    return images.decode_compressed(_parse_format(fields.encoding), fields.data, reduce=reduce,
                                    gray=gray)


def _decode_still(fields: wire.ImageFields, mode: _Mode) -> tuple[images.Decoded,
                                                                   np.ndarray | None]:
    """Decode a raw or compressed image message, and its luma when ``mode`` asks for one."""
    if mode.guard is not None:
        mode.guard.check(fields)
    decoded = _decode(fields, mode.reduce, mode.gray)
    luma = None
    if mode.depth_only:
        if mode.luma_reduce:
            luma_depth = (decoded if mode.luma_reduce == mode.reduce
                          else _decode(fields, mode.luma_reduce)).depth
            luma = None if luma_depth is None else images.depth_image(luma_depth)
    elif mode.luma_reduce:
        luma = (decoded.image if mode.gray and mode.luma_reduce == mode.reduce
                else _decode(fields, mode.luma_reduce, True).image)
    if mode.guard is not None:
        mode.guard.decoded(fields)
    return decoded, luma


def _with_decoder(
    tasks: Iterator[_Task], fmt: str, finish: Callable[..., Frame | None]
) -> Iterator[tuple[_Task, video.VideoDecoder]]:
    """Pair each task of a video stream with the stream's one decoder.

    The decoder is made for the stream's format, or, when its first messages were unreadable
    (``fmt`` empty), for the format of the first message that names a supported one; the
    messages before it are corrupt frames (``finish`` reports them).
    """
    decoder = video.VideoDecoder(fmt) if fmt else None
    for task in tasks:
        if decoder is None:
            try:
                decoder = video.VideoDecoder(task.image.encoding)
            except DecodeError as error:
                finish(task, error, None, None)
                continue
        yield task, decoder


def _video_images(picture: Any, mode: _Mode) -> tuple[images.Decoded, np.ndarray | None]:
    """Return a decoded video picture as the frame's image, and its luma when ``mode`` asks."""
    image = video.picture_array(picture, mode.reduce, mode.gray)
    luma = video.picture_array(picture, mode.luma_reduce, True) if mode.luma_reduce else None
    return images.Decoded(image, None), luma


def _decode_depth(task: _Task, mode: _Mode) -> images.Decoded | DecodeError | None:
    """Decode a frame's depth partner (None: it has none; the error: it is corrupt)."""
    if task.depth is None:
        return None
    try:
        return _decode(task.depth, mode.reduce)
    except DecodeError as error:
        return error


#: CameraInfo ``distortion_model`` values that mark an equirectangular panorama
PANORAMIC_MODELS = ("equirectangular", "equirect", "panoramic")


def _camera(fields: wire.CameraFields, reduce: int) -> CameraModel:
    k = fields.K.copy()
    width, height = fields.width, fields.height
    if reduce > 1:
        # Pixel coordinates shrink with the image: focal lengths and principal point scale by 1/r.
        k[:2, :] /= reduce
        width, height = images.reduced_size(width, height, reduce)
    # topolog's convention for panoramas (what `topolog sim` writes; see the README): the
    # CameraInfo distortion model names the projection.
    panoramic = fields.distortion_model.strip().lower() in PANORAMIC_MODELS
    return CameraModel(width, height, k, fields.D.copy(), fields.distortion_model, panoramic)


@dataclass(frozen=True)
class _Mode:
    """How :meth:`Recording.frames` decodes: size reduction, gray, and an extra luma decode."""

    reduce: int
    gray: bool
    luma_reduce: int
    depth_only: bool = False
    guard: _SizeGuard | None = None


class _Task:
    """One frame to decode: the image message and its chosen depth message."""

    __slots__ = ("topic", "index", "log_time", "stamp", "image", "depth", "camera")

    def __init__(self, topic: str, index: int, log_time: int, stamp: int,
                 image: wire.ImageFields, depth: wire.ImageFields | None,
                 camera: CameraModel | None) -> None:
        self.topic = topic
        self.index = index
        self.log_time = log_time
        self.stamp = stamp
        self.image = image
        self.depth = depth
        self.camera = camera


class Recording:
    """An open log (use :func:`open_recording`).

    Attributes
    ----------
    path : Path or str
        The log (a str for a URL: :mod:`topolog.recording.remote`), or the URL of a live source
        (``topolog.live.open_live``).
    format : str
        ``mcap``, ``ros1bag``, ``rosbag2`` or ``live``.
    stats : ReadStats
        Counters updated while reading.
    remote : RemoteFile or None
        For a log in object storage, the file it is read through (what it fetched).
    """

    def __init__(self, path: Path | str, source: Source, stats: ReadStats) -> None:
        self.path = path
        self.format = source.format
        self.stats = stats
        self.remote: Any = None
        self._source = source
        self._streams: list[StreamInfo] | None = None

    # ------------------------------------------------------------------------------ lifecycle
    def tap(self, on_message: Callable[[str, int, memoryview | None], None]) -> None:
        """Call ``on_message(topic, log_time, data)`` for each raw message read from now on.

        A live run republishes the messages it reads this way (``data`` is None for a message
        lost in a corrupt chunk).
        """
        self._source = _Tapped(self._source, on_message)

    def close(self) -> None:
        """Close the file."""
        self._source.close()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ------------------------------------------------------------------------------ listing
    def topics(self) -> dict[str, str]:
        """Every topic of the log mapped to its message type name."""
        return {t: m.message_type for t, m in self._source.topics().items()}

    def _image_topics(self) -> dict[str, str]:
        return {t: k for t, m in self._source.topics().items()
                if (k := wire.message_kind(m.message_type) or "") in wire.IMAGE_KINDS}

    def _info_topics(self) -> list[str]:
        return sorted(t for t, m in self._source.topics().items()
                      if wire.message_kind(m.message_type) == wire.CAMERA_INFO)

    def streams(self) -> list[StreamInfo]:
        """List the image and depth streams, with the depth and camera-info topics paired to each.

        Returns
        -------
        list of StreamInfo
            Sorted by topic. Counts, rate and duration come from the file's index when it has one.
        """
        if self._streams is not None:
            return self._streams
        metas = self._source.topics()
        rows: list[dict[str, Any]] = []
        for topic in sorted(self._image_topics()):
            meta = metas[topic]
            count, first, last = self._source.times(topic)
            row: dict[str, Any] = dict(topic=topic, message_type=meta.message_type, encoding="",
                                       message_count=count, duration_ns=max(0, last - first),
                                       extra={"message_encoding": meta.message_encoding,
                                              "first_log_time": first, "last_log_time": last})
            if count > 1 and last > first:
                row["rate_hz"] = (count - 1) * 1e9 / (last - first)
            kind = self._image_topics()[topic]
            parser = wire.parser_for(meta.message_encoding, kind)
            if parser is None:
                row.update(supported=False, reason=f"message encoding "
                           f"{quoted(meta.message_encoding)} is not supported")
                rows.append(row)
                continue
            row.update(self._peek(topic, parser, kind, count))
            rows.append(row)
        depth_topics = [r["topic"] for r in rows if r.get("is_depth")]
        image_topics = [r["topic"] for r in rows if not r.get("is_depth")]
        infos = self._info_topics()
        out = []
        for row in rows:
            if not row.get("is_depth"):
                row["depth_topic"] = pair_depth(row["topic"], depth_topics, image_topics)
            row["camera_info_topic"] = pair_camera_info(row["topic"], infos, len(rows))
            out.append(StreamInfo(**row))
        self._streams = out
        return out

    def _peek(self, topic: str, parser: Callable[[memoryview], Any], kind: str,
              count: int) -> dict[str, Any]:
        """Find the encoding, depth, support and size of a stream from its first readable messages.

        A stream none of whose first messages can be read (lost in corrupt chunks, malformed,
        absurd) is *unknown*: unsupported, with the reason, and never taken for a camera or for
        depth on the strength of its name.
        """
        first: dict[str, Any] | None = None
        why = "it has no messages" if count == 0 else "none of its messages could be read"
        tried = lost = 0
        for _, _, data in self._source.iter_raw([topic], None, None):
            if data is None:
                lost += 1
                if lost >= _PEEK_LOST:
                    break
                continue
            tried += 1
            try:
                fields = wire.safe_call(parser, data, kind)
                assert isinstance(fields, wire.ImageFields)
                ok, is_depth, reason = _supported(fields)
                if ok and fields.kind == wire.VIDEO:
                    width, height = self._video_size(topic, parser, fields.encoding)
                elif ok:
                    width, height = _size(fields)
                else:
                    raw = fields.kind == wire.RAW
                    width, height = (fields.width, fields.height) if raw else (0, 0)
            except DecodeError as error:
                why = f"its first messages are unreadable ({error.message})"
            else:
                found = dict(encoding=fields.encoding, supported=ok, is_depth=is_depth,
                             reason=reason, width=width, height=height)
                if ok:
                    return found
                first = first or found
            if tried >= _PEEK:
                break
        if first is not None:
            return first
        return dict(supported=False, reason=why)

    def _video_size(self, topic: str, parser: Callable[[memoryview], Any],
                    fmt: str) -> tuple[int, int]:
        """``(width, height)`` of a video stream's first picture; ``(0, 0)`` when none is near.

        Its first keyframe may come some messages in (a recording that starts inside a group of
        pictures): at most :data:`_PEEK_VIDEO` messages are decoded to find it.
        """
        decoder = video.VideoDecoder(fmt)
        for n, (_, _, data) in enumerate(self._source.iter_raw([topic], None, None)):
            if n >= _PEEK_VIDEO:
                break
            if data is None:
                continue
            try:
                settled = decoder.send(wire.safe_call(parser, data, wire.VIDEO).data)
            except DecodeError:
                continue
            for _, picture in settled:
                if not isinstance(picture, DecodeError):
                    return int(picture.width), int(picture.height)
        return 0, 0

    # ------------------------------------------------------------------------------ messages
    def messages(self, topic: str, start: int | None = None,
                 end: int | None = None) -> Iterator[tuple[int, object]]:
        """Decode every message of a topic (any type): ``(log_time ns, message object)``.

        The message object is what the format's generic decoder gives (mcap-ros2-support /
        mcap-ros1-support objects for MCAP, rosbags dataclasses for bags, a dict for JSON).
        Messages that fail to decode are skipped with a warning.
        """
        if topic not in self._source.topics():
            raise RecordingError(f"no topic {topic!r} (topics: {', '.join(self.topics())})",
                                 self.path)
        decode = self._source.decoder(topic)
        for _, log_time, data in self._source.iter_raw([topic], start, end):
            if data is None:
                continue
            self.stats.messages_read += 1
            try:
                obj = decode(data)
            except Exception as error:  # noqa: BLE001 - generic decoders raise anything on junk
                log.warning("%s: %s: skipping undecodable message at %d (%s)", self.path, topic,
                            log_time, error)
                continue
            yield log_time, obj

    def decoded(self, topics: Collection[str], start: int | None = None,
                end: int | None = None) -> Iterator[tuple[str, int, object]]:
        """Decode the messages of several topics in one pass: ``(topic, log_time ns, object)``.

        Like :meth:`messages` (the format's generic decoder; undecodable messages are skipped with
        a warning), in log-time order across the topics. A topic whose messages this reader
        cannot decode at all (e.g. protobuf of a type it has no parser for) is left out with one
        warning.
        """
        known = self._source.topics()
        decoders: dict[str, Callable[[memoryview], object]] = {}
        for topic in topics:
            if topic not in known:
                raise RecordingError(f"no topic {topic!r}", self.path)
            try:
                decoders[topic] = self._source.decoder(topic)
            except DecodeError as error:
                log.warning("%s", error)
        if not decoders:
            return
        warned: set[str] = set()
        for topic, log_time, data in self._source.iter_raw(list(decoders), start, end):
            if data is None:
                continue
            self.stats.messages_read += 1
            try:
                obj = decoders[topic](data)
            except Exception as error:  # noqa: BLE001 - generic decoders raise anything on junk
                if topic not in warned:
                    warned.add(topic)
                    log.warning("%s: %s: skipping undecodable messages (first at %d: %s)",
                                self.path, topic, log_time, error)
                continue
            yield topic, log_time, obj

    # ------------------------------------------------------------------------------ frames
    def check_depth(self, depth: str | None) -> None:
        """Refuse a depth topic (not ``None`` or ``"auto"``) that is no depth stream of the log.

        Raises
        ------
        RecordingError
        """
        if depth is None or depth == "auto":
            return
        streams = {s.topic: s for s in self.streams()}
        if depth not in streams or not streams[depth].is_depth:
            raise RecordingError(f"{depth!r} is not a depth stream of this log", self.path)

    def _resolve_depth(self, topic: str, depth: str | None) -> str | None:
        self.check_depth(depth)
        if depth is None:
            return None
        if depth == "auto":
            return next(s.depth_topic for s in self.streams() if s.topic == topic)
        return depth

    def frames(
        self,
        topic: str,
        depth: str | None = "auto",
        start: int | None = None,
        end: int | None = None,
        *,
        depth_tolerance_ns: int = 20_000_000,
        workers: int = 0,
        reduce: int = 1,
        gray: bool = False,
        luma_reduce: int = 0,
        quiet: bool = False,
    ) -> Iterator[Frame]:
        """Yield the decoded frames of an image or depth topic in log-time order.

        Parameters
        ----------
        topic : str
            An image stream (see :meth:`streams`), or a depth stream read on its own (a ToF or
            depth-only camera): each frame's :attr:`Frame.depth` is then the decoded depth and its
            :attr:`Frame.image` the gray :func:`images.depth_image` of it (near is bright), for
            display and for descriptors that need an image.
        depth : "auto", None or str
            ``"auto"`` pairs the stream's depth topic (:attr:`StreamInfo.depth_topic`), a topic name
            pairs that one, None reads no depth. A depth stream carries its own depth: only
            ``"auto"``, None or its own name are accepted for it.
        start, end : int, optional
            Log-time bounds in ns, inclusive.
        depth_tolerance_ns : int
            A depth frame pairs with the image of nearest header stamp when within this (20 ms).
        workers : int
            Decode in a pool of this many threads (0: in the calling thread); order is kept. A
            video stream decodes in one of them, frame after frame (:mod:`.video`).
        reduce : {1, 2, 4, 8}
            Decode at 1/reduce size (JPEG/PNG via ``cv2.IMREAD_REDUCED_*``; raw images
            area-averaged, depth subsampled); the camera model is scaled to match.
        gray : bool
            Yield ``(H, W) uint8`` gray images (luma): a JPEG is then decoded straight to gray,
            about twice as fast as to colour plus a conversion.
        luma_reduce : {0, 1, 2, 4, 8}
            Also decode each image to gray at 1/luma_reduce size into :attr:`Frame.luma`, exactly
            as ``gray=True, reduce=luma_reduce`` would decode it (0: no). A descriptor of the luma
            then gets the same input whether or not the colour image is decoded too.
        quiet : bool
            Count skipped frames in :attr:`stats` without logging them.

        Yields
        ------
        Frame
            ``index`` is the position of the message among all messages of the topic (also
            when ``start`` is given), so a corrupt frame (skipped, counted in :attr:`stats`)
            leaves a gap. A frame is corrupt when it cannot be decoded, when its encoding is not
            the stream's supported one, or when its header claims a size its bytes cannot hold or
            far larger than the stream's frames (:data:`MAX_SIZE_JUMP`); the first of each kind
            is logged, the others counted in one line at the end of the stream.

        Raises
        ------
        RecordingError
            Unknown topic, or a topic that is not an image stream.
        DecodeError
            The stream's encoding is not supported (the message names topic and encoding).
        """
        images.check_reduce(reduce)
        if luma_reduce:
            images.check_reduce(luma_reduce)
        kinds = self._image_topics()
        if topic not in kinds:
            known = ", ".join(sorted(kinds)) or "none"
            raise RecordingError(f"no image topic {topic!r} (image topics: {known})", self.path)
        info = {s.topic: s for s in self.streams()}[topic]
        if info.is_depth:
            if depth not in (None, "auto") and depth.strip("/") != topic.strip("/"):
                raise RecordingError(f"{topic} is a depth stream: it carries its own depth and "
                                     f"cannot be paired with {depth!r}", self.path)
            depth_topic = None
        else:
            depth_topic = self._resolve_depth(topic, depth)
        if not info.supported and info.encoding:
            raise DecodeError(f"{topic}: {info.reason}", self.path)
        mode = _Mode(reduce, gray, luma_reduce, info.is_depth, _SizeGuard(info.width, info.height))
        info_topic = info.camera_info_topic
        metas = self._source.topics()
        parse_image = wire.parser_for(metas[topic].message_encoding, kinds[topic])
        if parse_image is None:
            raise DecodeError(f"{topic}: {info.reason or 'unsupported message encoding'}",
                              self.path)
        parse_depth = (wire.parser_for(metas[depth_topic].message_encoding, kinds[depth_topic])
                       if depth_topic else None)
        parse_info = (wire.parser_for(metas[info_topic].message_encoding, wire.CAMERA_INFO)
                      if info_topic else None)
        warnings = _Warnings(self.path, topic, quiet=quiet)
        tasks = self._tasks(topic, depth_topic, info_topic, parse_image, parse_depth, parse_info,
                            start, end, depth_tolerance_ns, reduce, info.is_depth, warnings)
        finish = functools.partial(self._finish, mode=mode, warnings=warnings)
        try:
            if kinds[topic] == wire.VIDEO:
                # one decoder holds the stream's state: its frames decode in order
                yield from self._video_frames(_with_decoder(tasks, info.encoding, finish), mode,
                                              finish, workers)
                return
            if workers <= 0:
                for task in tasks:
                    frame = finish(*self._decode_pair(task, mode))
                    if frame is not None:
                        yield frame
                return
            yield from self._pooled(tasks, workers, mode, finish)
        finally:
            warnings.flush()

    def frame_at(self, topic: str, log_time: int) -> Frame | None:
        """Decode the frame of an image topic logged at ``log_time``, without depth.

        A still image is read alone, through the index. A video frame decodes only after the
        keyframe before it: its stream is read from :data:`VIDEO_LOOKBACK_NS` earlier, and the
        frames on the way are neither counted in :attr:`stats` nor reported (those before that
        keyframe cannot decode).

        Returns
        -------
        Frame or None
            None when no frame of the topic at that time decodes.
        """
        if self._image_topics().get(topic) != wire.VIDEO:
            return next(iter(self.frames(topic, depth=None, start=log_time, end=log_time)), None)
        found = None
        # the frames read on the way are not the run's: they go uncounted, and unreported
        counted, self.stats = self.stats, ReadStats()
        try:
            for frame in self.frames(topic, depth=None, end=log_time, quiet=True,
                                     start=max(0, log_time - VIDEO_LOOKBACK_NS)):
                if frame.log_time == log_time:
                    found = frame
        finally:
            self.stats = counted
        return found

    def _pooled(self, tasks: Iterator[_Task], workers: int, mode: _Mode,
                finish: Callable[..., Frame | None]) -> Iterator[Frame]:
        # Decoding runs in threads (OpenCV releases the GIL); results are taken in submission
        # order, with a bounded queue so memory stays flat however far ahead reading gets.
        pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="topolog-decode")
        pending: deque[Future[tuple[_Task, images.Decoded | DecodeError,
                                    images.Decoded | DecodeError | None,
                                    np.ndarray | None]]] = deque()
        limit = 4 * workers
        try:
            for task in tasks:
                pending.append(pool.submit(self._decode_pair, task, mode))
                if len(pending) >= limit:
                    frame = finish(*pending.popleft().result())
                    if frame is not None:
                        yield frame
            while pending:
                frame = finish(*pending.popleft().result())
                if frame is not None:
                    yield frame
        finally:
            for future in pending:
                future.cancel()
            pool.shutdown(wait=True)

    @staticmethod
    def _decode_pair(task: _Task, mode: _Mode) -> tuple[
            _Task, images.Decoded | DecodeError, images.Decoded | DecodeError | None,
            np.ndarray | None]:
        try:
            decoded, luma = _decode_still(task.image, mode)
        except DecodeError as error:
            return task, error, None, None
        return task, decoded, _decode_depth(task, mode), luma

    def _video_frames(self, tasks: Iterator[tuple[_Task, video.VideoDecoder]], mode: _Mode,
                      finish: Callable[..., Frame | None], workers: int) -> Iterator[Frame]:
        """Decode a video stream's frames in order, each from its own picture (:mod:`.video`).

        A frame is yielded once its message is settled: at once, or as many messages later as
        the decoder holds pictures back. With ``workers``, the decoding runs in one helper thread
        (it must stay in order), ahead of the frames taken here.
        """
        sent: deque[tuple[int, _Task]] = deque()  # by message number, not yet yielded
        depths: dict[int, images.Decoded | DecodeError | None] = {}
        settled: dict[int, Any] = {}

        decoder: video.VideoDecoder | None = None  # the stream's, once a task brings it

        def decode(task: _Task | None,
                   decoder: video.VideoDecoder) -> tuple[Any, list[tuple[int, Any]]]:
            # the picture arrays and the depth are made here too, off the frames' thread
            out = decoder.flush() if task is None else decoder.send(task.image.data)
            depth = None if task is None else _decode_depth(task, mode)
            return depth, [(n, p if isinstance(p, DecodeError) else _video_images(p, mode))
                           for n, p in out]

        def take(number: int | None, result: tuple[Any, list[tuple[int, Any]]]) -> Iterator[Frame]:
            depth, done = result
            if number is not None:
                depths[number] = depth
            settled.update(done)
            while sent and sent[0][0] in settled:
                first, task = sent.popleft()
                image = settled.pop(first)
                frame = (finish(task, image, None, None) if isinstance(image, DecodeError)
                         else finish(task, image[0], depths.pop(first), image[1]))
                depths.pop(first, None)
                if frame is not None:
                    yield frame

        if workers <= 0:
            for number, (task, decoder) in enumerate(tasks):
                sent.append((number, task))
                yield from take(number, decode(task, decoder))
            if decoder is not None:
                yield from take(None, decode(None, decoder))
            return
        pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="topolog-video")
        pending: deque[tuple[int, Future[tuple[Any, list[tuple[int, Any]]]]]] = deque()
        try:
            for number, (task, decoder) in enumerate(tasks):
                sent.append((number, task))
                pending.append((number, pool.submit(decode, task, decoder)))
                if len(pending) >= 4:
                    first, future = pending.popleft()
                    yield from take(first, future.result())
            while pending:
                first, future = pending.popleft()
                yield from take(first, future.result())
            if decoder is not None:
                yield from take(None, pool.submit(decode, None, decoder).result())
        finally:
            for _, future in pending:
                future.cancel()
            pool.shutdown(wait=True)

    def _finish(self, task: _Task, image: images.Decoded | DecodeError,
                depth: images.Decoded | DecodeError | None,
                luma: np.ndarray | None = None, *, mode: _Mode,
                warnings: _Warnings) -> Frame | None:
        stats = self.stats
        why: object = None
        if isinstance(image, DecodeError):
            why = image.message
        elif mode.depth_only and image.depth is None:
            why = "it holds an image, not depth"
        elif not mode.depth_only and image.image is None:
            why = "it holds depth, not an image"
        if why is not None:
            stats.frames_skipped += 1
            stats.skipped_frames.append(SkippedFrame(task.topic, task.index, task.log_time,
                                                     task.stamp))
            warnings.warn("corrupt", "%s: skipping frame %d at %d: %s", self.path, task.index,
                          task.log_time, why)
            return None
        assert not isinstance(image, DecodeError)
        if mode.depth_only:
            assert image.depth is not None
            stats.frames_decoded += 1
            return Frame(index=task.index, topic=task.topic, log_time=task.log_time,
                         stamp=task.stamp, image=images.depth_image(image.depth),
                         depth=image.depth, camera=task.camera, luma=luma)
        depth_array = None
        if isinstance(depth, DecodeError):
            stats.depth_unmatched += 1
            warnings.warn("depth", "%s: frame %d has corrupt depth, yielded without: %s",
                          self.path, task.index, depth.message)
        elif depth is not None:
            depth_array = depth.depth
        stats.frames_decoded += 1
        assert image.image is not None
        return Frame(index=task.index, topic=task.topic, log_time=task.log_time, stamp=task.stamp,
                     image=image.image, depth=depth_array, camera=task.camera, luma=luma)

    def _tasks(
        self,
        topic: str,
        depth_topic: str | None,
        info_topic: str | None,
        parse_image: Callable[[memoryview], Any],
        parse_depth: Callable[[memoryview], Any] | None,
        parse_info: Callable[[memoryview], Any] | None,
        start: int | None,
        end: int | None,
        tolerance: int,
        reduce: int,
        depth_only: bool,
        warnings: _Warnings,
    ) -> Iterator[_Task]:
        """Read the image, depth and camera-info topics in one pass; pair depth by stamp."""
        stats = self.stats
        path = self.path
        camera: CameraModel | None = None
        if info_topic and parse_info is not None:
            camera = self._first_camera(info_topic, parse_info, reduce)
        checked: dict[str, str] = {}  # encoding -> why its frames are skipped ("" when not)
        index = -1
        if start is not None and start > 0:
            # Frame.index counts every message of the topic, also those before ``start``.
            count_before = getattr(self._source, "count_before", None)
            index = (count_before(topic, start) if count_before is not None else
                     sum(1 for _ in self._source.iter_raw([topic], None, start - 1))) - 1
        pending: deque[tuple[int, int, int, wire.ImageFields, CameraModel | None]] = deque()
        depths: deque[tuple[int, wire.ImageFields]] = deque()
        wanted = [t for t in (topic, depth_topic, info_topic) if t]

        def best_depth(key: int) -> wire.ImageFields | None:
            best = None
            best_gap = tolerance + 1
            for dkey, fields in depths:
                gap = abs(dkey - key)
                if gap < best_gap:
                    best, best_gap = fields, gap
            return best

        def ready(now: int, final: bool) -> Iterator[_Task]:
            while pending:
                idx, lt, key, fields, cam = pending[0]
                if depth_topic is not None and not final:
                    newest = depths[-1][0] if depths else None
                    # Wait until no later depth message can be nearer (stamps grow), or give up
                    # after a horizon so a silent depth stream cannot hold frames back forever.
                    if (newest is None or newest < key + tolerance) and now - lt < _PAIR_HORIZON_NS:
                        return
                pending.popleft()
                match = best_depth(key) if depth_topic is not None else None
                if depth_topic is not None and match is None:
                    stats.depth_unmatched += 1
                while depths and depths[0][0] < key - tolerance:
                    depths.popleft()
                yield _Task(topic, idx, lt, key, fields, match, cam)

        for msg_topic, log_time, data in self._source.iter_raw(wanted, start, end):
            stats.messages_read += data is not None
            if msg_topic == topic:
                index += 1
                if not 0 <= log_time <= wire.INT64_MAX:
                    # MCAP log times are uint64 and rosbag2's int64: before 1970 or past 2262 a
                    # record is corrupt, and no frame or overlay of topolog's (written as uint64,
                    # held as int64 ns) can stand at it
                    stats.frames_skipped += 1
                    stats.frames_out_of_time += 1
                    warnings.warn("corrupt", "%s: skipping frame %d: log time %d ns is %s", path,
                                  index, log_time,
                                  "before 1970" if log_time < 0 else "past the year 2262")
                    continue
                if data is None:  # lost with a corrupt chunk (already reported)
                    stats.frames_skipped += 1
                    stats.skipped_frames.append(SkippedFrame(topic, index, log_time, log_time))
                    continue
                try:
                    fields = wire.safe_call(parse_image, data, "image")
                except DecodeError as error:
                    stats.frames_skipped += 1
                    stats.skipped_frames.append(SkippedFrame(topic, index, log_time, log_time))
                    warnings.warn("malformed", "%s: %s: skipping malformed message %d: %s", path,
                                  topic, index, error.message)
                    continue
                why = checked.get(fields.encoding)
                if why is None:
                    ok, is_depth, reason = _supported(fields)
                    why = checked[fields.encoding] = (
                        reason if not ok else "it holds depth, not an image"
                        if is_depth and not depth_only else "it holds an image, not depth"
                        if depth_only and not is_depth else "")
                if why:
                    # The stream's own encoding is supported (frames() checked): a message in
                    # another one is a corrupt frame of it, not a reason to drop the stream.
                    stats.frames_skipped += 1
                    stats.skipped_frames.append(SkippedFrame(topic, index, log_time, log_time))
                    warnings.warn("corrupt", "%s: skipping frame %d at %d: %s", path, index,
                                  log_time, why)
                    continue
                pending.append((index, log_time, _key(fields.stamp, log_time), fields, camera))
            elif data is None:
                continue
            elif msg_topic == depth_topic and parse_depth is not None:
                try:
                    dfields = wire.safe_call(parse_depth, data, "depth")
                except DecodeError as error:
                    warnings.warn("depth_malformed", "%s: %s: skipping malformed depth message: %s",
                                  path, msg_topic, error.message)
                    continue
                depths.append((_key(dfields.stamp, log_time), dfields))
            elif msg_topic == info_topic and parse_info is not None:
                try:
                    camera = _camera(wire.safe_call(parse_info, data, "camera_info"), reduce)
                except DecodeError as error:
                    warnings.warn("camera_info", "%s: %s: skipping malformed CameraInfo: %s", path,
                                  msg_topic, error.message)
                continue
            yield from ready(log_time, False)
        yield from ready(0, True)

    def _first_camera(self, info_topic: str, parse_info: Callable[[memoryview], Any],
                      reduce: int) -> CameraModel | None:
        # Frames logged before the first CameraInfo still get the camera model.
        for n, (_, _, data) in enumerate(self._source.iter_raw([info_topic], None, None)):
            if data is None:
                continue
            try:
                return _camera(wire.safe_call(parse_info, data, "camera_info"), reduce)
            except DecodeError:
                if n > _PEEK:
                    return None
        return None


class _Tapped:
    """A :class:`Source` that hands every raw message it yields to a callback first."""

    def __init__(self, source: Source,
                 on_message: Callable[[str, int, memoryview | None], None]) -> None:
        self._inner = source
        self._on_message = on_message
        self.format = source.format

    def __getattr__(self, name: str) -> Any:  # count_before and the like, when the source has them
        return getattr(self._inner, name)

    def topics(self) -> dict[str, Any]:
        return self._inner.topics()

    def times(self, topic: str) -> tuple[int, int, int]:
        return self._inner.times(topic)

    def decoder(self, topic: str) -> Callable[[memoryview], object]:
        return self._inner.decoder(topic)

    def close(self) -> None:
        self._inner.close()

    def iter_raw(self, topics: Collection[str], start: int | None,
                 end: int | None) -> Iterator[tuple[str, int, memoryview | None]]:
        for topic, log_time, data in self._inner.iter_raw(topics, start, end):
            self._on_message(topic, log_time, data)
            yield topic, log_time, data
