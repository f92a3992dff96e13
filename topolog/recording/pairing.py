"""Which depth and camera-info topics belong to which image topic (by camera namespace)."""

from __future__ import annotations

from collections.abc import Sequence

# Path components that say what kind of stream a topic is, not which camera it comes from.
_GENERIC = frozenset({
    "", "image", "image_raw", "image_rect", "image_rect_raw", "image_color", "image_rect_color",
    "image_mono", "compressed", "compresseddepth", "depth", "depth_registered", "color", "rgb",
    "raw", "camera_info", "aligned_depth_to_color", "mono", "theora", "ffmpeg",
})


def _parts(topic: str) -> list[str]:
    return [p for p in topic.split("/") if p]


def _names(topic: str) -> set[str]:
    return {p.lower() for p in _parts(topic)} - _GENERIC


def _best(
    topic: str, candidates: Sequence[str], common: frozenset[str] = frozenset()
) -> str | None:
    # Score by (names shared, -names differing); a candidate qualifies when it shares a camera name
    # or differs in none (``/cam/color/image`` and ``/cam/depth/image`` once ``cam`` is common).
    mine = _names(topic) - common
    scored = []
    for c in candidates:
        theirs = _names(c) - common
        shared, differ = len(mine & theirs), len(mine ^ theirs)
        if shared or not differ:
            scored.append(((shared, -differ), c))
    scored.sort(reverse=True)
    if not scored:
        return None
    if len(scored) > 1 and scored[1][0] == scored[0][0]:
        return None  # ambiguous: better no pairing than a wrong one
    return scored[0][1]


def pair_depth(image_topic: str, depth_topics: Sequence[str],
               image_topics: Sequence[str]) -> str | None:
    """Find the depth topic of the camera that publishes ``image_topic``.

    The one sharing most camera-name components (``/spot/camera/frontleft/image`` pairs with
    ``/spot/depth/frontleft/image``), ignoring components every stream has (the robot's name);
    when the log has exactly one image and one depth stream, they pair whatever their names.
    None when no unambiguous match exists.

    Parameters
    ----------
    image_topic : str
        The image stream to pair.
    depth_topics : sequence of str
        The log's depth streams.
    image_topics : sequence of str
        The log's image streams (``image_topic`` among them).

    Returns
    -------
    str or None
        The paired depth topic.
    """
    if not depth_topics:
        return None
    if len(image_topics) == 1 and len(depth_topics) == 1:
        return depth_topics[0]
    names = [_names(t) for t in [*image_topics, *depth_topics]]
    common = frozenset(set.intersection(*names)) if names else frozenset()
    return _best(image_topic, depth_topics, common)


def pair_camera_info(topic: str, info_topics: Sequence[str], n_streams: int) -> str | None:
    """Find the ``CameraInfo`` topic of ``topic``.

    That is ``<namespace>/camera_info`` walking up the topic's namespaces, else the best-matching
    name, else the only one when there is a single stream.

    Parameters
    ----------
    topic : str
        The image or depth stream.
    info_topics : sequence of str
        The log's ``CameraInfo`` topics.
    n_streams : int
        The number of image and depth streams in the log.

    Returns
    -------
    str or None
        The paired ``CameraInfo`` topic; None when there is no match.
    """
    if not info_topics:
        return None
    parts = _parts(topic)
    available = set(info_topics)
    for k in range(len(parts) - 1, -1, -1):
        candidate = "/" + "/".join(parts[:k] + ["camera_info"])
        if candidate in available:
            return candidate
    best = _best(topic, info_topics)
    if best is not None:
        return best
    if len(info_topics) == 1 and n_streams == 1:
        return info_topics[0]
    return None
