"""Define the records that flow out of a recording: :class:`Frame` and :class:`StreamInfo`.

The camera model a frame carries is :class:`topolog.camera.CameraModel`.

Time is integer nanoseconds everywhere (``log_time`` is when the message was logged, ``stamp`` is
the message header stamp, or ``log_time`` when the message has no header).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from topolog.camera import CameraModel


@dataclass(frozen=True)
class Frame:
    """One decoded camera image, with its depth image when one was paired.

    Attributes
    ----------
    index : int
        0-based position of the frame in its stream (counting frames that failed to decode, so that
        indices match message order in the log).
    topic : str
        Image topic the frame comes from.
    log_time : int
        Log time in nanoseconds.
    stamp : int
        Header stamp in nanoseconds (``log_time`` when the message has no header).
    image : (H, W) or (H, W, 3) uint8
        The image, RGB channel order for colour.
    depth : (H', W') float32 or None
        Depth in metres, NaN where invalid; None when no depth frame was paired.
    camera : CameraModel or None
        The camera model when known.
    luma : (h, w) uint8 or None
        A gray decode of the same message (``frames(..., luma_reduce=r)``), possibly at a reduced
        size; None when not asked for.
    """

    index: int
    topic: str
    log_time: int
    stamp: int
    image: np.ndarray
    depth: np.ndarray | None = None
    camera: CameraModel | None = None
    luma: np.ndarray | None = None

    @property
    def gray(self) -> np.ndarray:
        """Return the image as ``(H, W) uint8`` grayscale.

        That is :attr:`luma` when decoded, else the image itself when gray, else its luma
        (ITU-R BT.601 weights as in OpenCV).
        """
        if self.luma is not None:
            return self.luma
        if self.image.ndim == 2:
            return self.image
        import cv2

        return cv2.cvtColor(self.image, cv2.COLOR_RGB2GRAY)


@dataclass(frozen=True)
class StreamInfo:
    """An image or depth stream found in a recording (one row of ``topolog info``).

    Attributes
    ----------
    topic : str
    message_type : str
        e.g. ``sensor_msgs/msg/Image``, ``sensor_msgs/msg/CompressedImage``, ``foxglove.RawImage``.
    encoding : str
        Pixel encoding (``rgb8``, ``16UC1``...) or compressed format string (``jpeg``,
        ``16UC1; compressedDepth png``); ``""`` when no message could be inspected.
    message_count : int
    width, height : int
        Resolution of the first decodable message (0 when unknown).
    rate_hz : float
        Mean message rate over the stream's duration (0.0 for fewer than two messages).
    duration_ns : int
        Last minus first log time.
    is_depth : bool
        True when the stream carries depth (16UC1, 32FC1, compressedDepth).
    supported : bool
        False when topolog cannot decode the encoding; ``reason`` says why.
    depth_topic : str or None
        For an image stream, the depth stream paired with it (same camera namespace), if any.
    camera_info_topic : str or None
        The ``CameraInfo`` topic of the same camera, if any.
    reason : str
        Why the stream is unsupported, ``""`` otherwise.
    """

    topic: str
    message_type: str
    encoding: str
    message_count: int
    width: int = 0
    height: int = 0
    rate_hz: float = 0.0
    duration_ns: int = 0
    is_depth: bool = False
    supported: bool = True
    depth_topic: str | None = None
    camera_info_topic: str | None = None
    reason: str = ""
    extra: dict[str, object] = field(default_factory=dict)
