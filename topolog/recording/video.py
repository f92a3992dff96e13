"""Frames of a compressed video stream (``foxglove.CompressedVideo``): H.264, H.265, VP9 and AV1.

A video frame is not a picture on its own: a P-frame holds what changed since the frames before
it. So a stream decodes in message order, from a keyframe on, with one decoder that keeps its
state (:class:`VideoDecoder`, one per stream and run). Foxglove's ``CompressedVideo`` puts exactly
one frame in each message and allows no B-frames, so message k decodes to picture k at once, with
no delay. topolog checks that rather than assume it: each packet carries its message number as
its presentation stamp, and a picture that comes out with another number means the stream
reorders frames. Every picture would then be given to the wrong message, so the stream is refused
(:class:`ReorderedStream`), with what to do.

What a frame that cannot be decoded is skipped for (:class:`~topolog.errors.DecodeError`, counted
like any corrupt frame):

* the frames before the stream's first keyframe (a recording or a live subscription that starts
  inside a group of pictures): nothing can decode them;
* an empty message, a packet the decoder rejects, or a picture it outputs flagged as corrupt;
* a packet that gives no picture after the first one.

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

from topolog.errors import DecodeError, RecordingError
from topolog.recording import images
from topolog.recording.quote import quoted

#: ``foxglove.CompressedVideo`` formats and the libavcodec decoder of each. AV1 goes to dav1d:
#: FFmpeg's own ``av1`` decoder needs a hardware accelerator.
DECODERS: dict[str, str] = {"h264": "h264", "h265": "hevc", "vp9": "vp9", "av1": "libdav1d"}
#: How to get the optional video decoder.
INSTALL_HINT = "pip install 'topolog[video]'"


class ReorderedStream(RecordingError):
    """A video stream whose pictures come out in another order than its messages (B-frames)."""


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
    """Decode one video stream's messages, in order, one picture per message.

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
        # Frame threads hold back one picture per thread: one thread keeps picture k on message k.
        self._codec.thread_count = 1
        # libavcodec refuses a larger picture before it allocates one (a lying parameter set)
        self._codec.options = {"max_pixels": str(images.MAX_PIXELS)}
        self._number = 0
        self._started = False  # a picture has come out (the stream's first keyframe decoded)

    def decode(self, data: bytes | memoryview) -> Any:
        """Decode the next message's frame: its picture, an ``av.VideoFrame``.

        Raises
        ------
        DecodeError
            The frame cannot be decoded (see the module docstring); the decoder stays usable for
            the next message.
        ReorderedStream
            The stream reorders frames: none of its pictures can be given to its message.
        """
        number = self._number
        self._number += 1
        if not len(data):
            # an empty packet tells libavcodec the stream has ended: it would decode nothing more
            raise DecodeError(f"empty {self.format} frame")
        packet = self._av.Packet(bytes(data))
        packet.pts = number
        try:
            pictures = self._codec.decode(packet)
        except self._av.FFmpegError as error:
            if not self._started:
                raise DecodeError(f"{self.format} frame before the stream's first keyframe "
                                  f"(decoding starts at one): {error.strerror}") from None
            raise DecodeError(f"corrupt {self.format} frame: {error.strerror}") from None
        if not pictures:
            raise DecodeError(
                f"{self.format} frame before the stream's first keyframe (decoding starts at one)"
                if not self._started else f"{self.format} frame gave no picture")
        picture = pictures[-1]
        self._started = True
        if picture.pts != number:
            raise ReorderedStream(
                f"{self.format} message {number} decoded to the picture of message {picture.pts}: "
                "the stream reorders frames (B-frames), which foxglove.CompressedVideo does not "
                "allow; re-encode it without B-frames (x264: -bf 0 or -tune zerolatency)")
        if picture.is_corrupt:
            raise DecodeError(f"corrupt {self.format} frame: decoded with errors")
        if picture.width * picture.height > images.MAX_PIXELS:
            raise DecodeError(f"{self.format} frame of {picture.width}x{picture.height} pixels, "
                              f"above the {images.MAX_PIXELS} pixel cap")
        return picture


#: Pixel formats whose first plane is the luma at full resolution, one byte a pixel.
_LUMA_FIRST = frozenset({"yuv420p", "yuvj420p", "yuv422p", "yuvj422p", "yuv440p", "yuvj440p",
                         "yuv444p", "yuvj444p", "nv12", "nv21", "gray"})
#: Studio-range luma (16-235, video's usual) to full range (0-255), as libswscale converts it.
_STUDIO_TO_FULL = np.clip(np.round((np.arange(256) - 16) * (255 / 219)), 0, 255).astype(np.uint8)
#: ``AVColorRange`` of full-range ("JPEG") pictures.
_FULL_RANGE = 2


def picture_array(picture: Any, reduce: int = 1, gray: bool = False) -> np.ndarray:
    """Return a decoded picture as an image at 1/``reduce`` size (area-averaged, as raw frames).

    Gray is the picture's own luma plane, brought to full range: the same values as libswscale's
    conversion to gray, at a quarter of its cost.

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
        array = np.array(luma) if full else cv2.LUT(luma, _STUDIO_TO_FULL)
    else:
        array = np.ascontiguousarray(picture.to_ndarray(format="gray" if gray else "rgb24"))
    return images.shrink_image(array, reduce)
