"""Frames of a compressed video stream (``foxglove.CompressedVideo``): H.264, H.265, VP9 and AV1.

A video frame is not a picture on its own: a P-frame holds what changed since the frames before
it. So a stream decodes in message order, from a keyframe on, with one decoder that keeps its
state (:class:`VideoDecoder`, one per stream and run). Foxglove's ``CompressedVideo`` puts one
frame in each message and allows no B-frames, but a decoder may still hold pictures back: an
H.264 parameter set may declare reordering that the stream never uses, and a decoder then keeps
that many pictures before it gives the first one out. So topolog does not take the picture that
comes out of a packet for that packet's: it stamps each packet with its message number, and each
picture goes to the message whose number it carries (:meth:`VideoDecoder.send`). A picture that
comes out late, or out of order (a stream with B-frames), still reaches its own message.

What a frame that cannot be decoded is skipped for (:class:`~topolog.errors.DecodeError`, counted
like any corrupt frame):

* the frames before the stream's first keyframe (a recording or a live subscription that starts
  inside a group of pictures): nothing can decode them;
* an empty message, a packet the decoder rejects, or a picture it outputs flagged as corrupt;
* a message whose picture has not come out :data:`MAX_DELAY` packets later (no decoder holds
  back more), or by the end of the stream.

A packet that damages the decoder's reference frames without being rejected shows in the next
pictures as concealment artefacts, up to the next keyframe; no decoder can tell those apart.

Decoding uses PyAV (FFmpeg's libavcodec), an optional dependency: ``pip install
'topolog[video]'``. It is imported when a video stream is first read, so every other input works
without it; without it a video stream is unsupported and says what to install.
"""

from __future__ import annotations

import functools
from types import ModuleType
from typing import Any

import cv2
import numpy as np

from topolog.errors import DecodeError
from topolog.recording import images
from topolog.recording.quote import quoted

#: ``foxglove.CompressedVideo`` formats and the libavcodec decoder of each. AV1 goes to dav1d:
#: FFmpeg's own ``av1`` decoder needs a hardware accelerator.
DECODERS: dict[str, str] = {"h264": "h264", "h265": "hevc", "vp9": "vp9", "av1": "libdav1d"}
#: How to get the optional video decoder.
INSTALL_HINT = "pip install 'topolog[video]'"
#: Packets after its own by which a message's picture must have come out (H.264 and H.265 allow a
#: decoder to hold back at most 16 pictures); later, the message gave none.
MAX_DELAY = 32
#: What :meth:`VideoDecoder.send` gives for each message it has settled: the message's number and
#: its picture (an ``av.VideoFrame``), or why it has none.
Settled = tuple[int, "Any | DecodeError"]


@functools.cache
def _pyav() -> ModuleType | None:
    try:
        import av
    except ImportError:
        return None
    return av


def decoder_name(fmt: str) -> str | None:
    """Return the libavcodec decoder of a ``CompressedVideo`` ``format`` (None: not video)."""
    return DECODERS.get(fmt.strip().lower())


def unsupported_reason(fmt: str) -> str:
    """Why frames of video format ``fmt`` cannot be decoded here (``""`` when they can)."""
    name = decoder_name(fmt)
    if name is None:
        return (f"unsupported video format {quoted(fmt)} (foxglove.CompressedVideo formats: "
                f"{', '.join(DECODERS)})")
    av = _pyav()
    if av is None:
        return f"{fmt} video needs PyAV, which is not installed: {INSTALL_HINT}"
    try:
        av.codec.Codec(name, "r")
    except Exception:  # noqa: BLE001 - PyAV raises its own errors for an unknown codec
        return f"this PyAV ({av.__version__}) has no {name} decoder for {fmt} video"
    return ""


class VideoDecoder:
    """Decode one video stream's messages, in order, each to its own picture.

    Parameters
    ----------
    fmt : str
        The stream's ``format`` (``h264``, ``h265``, ``vp9``, ``av1``).

    Raises
    ------
    DecodeError
        The format is not one of :data:`DECODERS`, or PyAV (or its decoder) is missing.
    """

    def __init__(self, fmt: str) -> None:
        reason = unsupported_reason(fmt)
        if reason:
            raise DecodeError(reason)
        av = _pyav()
        assert av is not None
        self.format = fmt
        self._av = av
        self._codec = av.CodecContext.create(decoder_name(fmt), "r")
        # Frame threads hold back one picture per thread: one thread gives each out at once.
        self._codec.thread_count = 1
        # libavcodec refuses a larger picture before it allocates one (a lying parameter set)
        self._codec.options = {"max_pixels": str(images.MAX_PIXELS)}
        self._next = 0  # the number of the next message
        self._waiting: dict[int, None] = {}  # numbers sent, picture not out yet (in order)
        self._started = False  # a picture has come out (the stream's first keyframe decoded)

    def send(self, data: bytes | memoryview) -> list[Settled]:
        """Decode the next message's frame; return the messages this settled, in order.

        A message is settled when its picture comes out, or when it can have none: its packet
        was refused, or :data:`MAX_DELAY` packets went by without its picture. Every message is
        settled once, by this call or a later one, or by :meth:`flush`.

        Returns
        -------
        list of (int, av.VideoFrame or DecodeError)
            By message number (the count of :meth:`send` calls before the message's).
        """
        number = self._next
        self._next += 1
        settled: dict[int, Any] = {}
        if not len(data):
            # an empty packet tells libavcodec the stream has ended: it would decode nothing more
            settled[number] = DecodeError(f"empty {self.format} frame")
        else:
            packet = self._av.Packet(bytes(data))
            packet.pts = number
            try:
                pictures = self._codec.decode(packet)
            except self._av.FFmpegError as error:
                settled[number] = DecodeError(self._refused(error.strerror))
            else:
                self._waiting[number] = None
                self._take(pictures, settled)
        for old in [n for n in self._waiting if n <= number - MAX_DELAY]:
            del self._waiting[old]
            settled[old] = DecodeError(self._refused(None))
        return sorted(settled.items())

    def flush(self) -> list[Settled]:
        """Take the pictures the decoder still holds at the end; settle every waiting message."""
        settled: dict[int, Any] = {}
        if self._waiting:
            try:
                self._take(self._codec.decode(None), settled)
            except self._av.FFmpegError:  # pragma: no cover - draining does not decode anew
                pass
        for old in list(self._waiting):
            del self._waiting[old]
            settled[old] = DecodeError(self._refused(None))
        return sorted(settled.items())

    def _take(self, pictures: list[Any], settled: dict[int, Any]) -> None:
        for picture in pictures:
            number = picture.pts
            if number not in self._waiting:
                continue  # a second picture from one message, or one given up on
            del self._waiting[number]
            self._started = True
            if picture.is_corrupt:
                settled[number] = DecodeError(f"corrupt {self.format} frame: decoded with errors")
            elif picture.width * picture.height > images.MAX_PIXELS:
                settled[number] = DecodeError(
                    f"{self.format} frame of {picture.width}x{picture.height} pixels, above the "
                    f"{images.MAX_PIXELS} pixel cap")
            else:
                settled[number] = picture

    def _refused(self, why: str | None) -> str:
        if not self._started:
            return (f"{self.format} frame before the stream's first keyframe (decoding starts at "
                    f"one){': ' + why if why else ''}")
        if why:
            return f"corrupt {self.format} frame: {why}"
        return f"{self.format} frame gave no picture"


#: Pixel formats whose first plane is the luma at full resolution, one byte a pixel.
_LUMA_FIRST = frozenset({"yuv420p", "yuvj420p", "yuv422p", "yuvj422p", "yuv440p", "yuvj440p",
                         "yuv444p", "yuvj444p", "nv12", "nv21", "gray"})
#: ``AVColorRange`` of full-range ("JPEG") pictures.
_FULL_RANGE = 2


def picture_array(picture: Any, reduce: int = 1, gray: bool = False) -> np.ndarray:
    """Return a decoded picture as an image at 1/``reduce`` size (area-averaged, as raw frames).

    Gray is the picture's own luma plane, brought to full range: the same values as libswscale's
    conversion to gray, at a quarter of its cost. Other formats (10-bit ones among them) go
    through libswscale, which is as fast there (measured at 640x480: 0.3-0.6 ms a picture) and
    dithers 10 bits down to 8.

    Parameters
    ----------
    picture : av.VideoFrame
    reduce : {1, 2, 4, 8}
    gray : bool
        Luma only.

    Returns
    -------
    (H, W) uint8 when ``gray``, else (H, W, 3) uint8 RGB
    """
    name = picture.format.name
    if gray and name in _LUMA_FIRST:
        plane = picture.planes[0]
        rows = np.frombuffer(plane, np.uint8).reshape(picture.height, plane.line_size)
        luma = rows[:, : picture.width]
        full = name.startswith("yuvj") or name == "gray" or picture.color_range == _FULL_RANGE
        array = np.array(luma) if full else cv2.LUT(luma, images.STUDIO_TO_FULL)
    else:
        array = np.ascontiguousarray(picture.to_ndarray(format="gray" if gray else "rgb24"))
    return images.shrink_image(array, reduce)
