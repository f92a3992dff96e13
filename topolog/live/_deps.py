"""Lazy imports of the ``live`` extra (``pip install 'topolog[live]'``)."""

from __future__ import annotations

from typing import Any

from topolog.errors import MissingExtraError


def foxglove() -> Any:
    """Import the Foxglove SDK (``foxglove-sdk``).

    Raises
    ------
    MissingExtraError
        Naming the ``live`` extra.
    """
    try:
        import foxglove as module
    except ImportError:
        raise MissingExtraError("foxglove-sdk", "live") from None
    return module


def websockets_sync_client() -> Any:
    """Import ``websockets.sync.client`` (websockets >= 15: keep-alive pings in the sync client).

    Raises
    ------
    MissingExtraError
        Naming the ``live`` extra.
    """
    try:
        from websockets.sync import client as module
    except ImportError:
        raise MissingExtraError("websockets", "live") from None
    return module
