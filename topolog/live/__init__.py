"""topolog.live: Foxglove WebSocket transport (issue 16, "Live in Foxglove").

* :class:`LiveServer` / :class:`LiveChannel`: publish channels to Foxglove (over ``foxglove-sdk``).
* :class:`LiveClient`: subscribe to a robot's Foxglove WebSocket server (protocol v1, over
  ``websockets``), with reconnection.
* :class:`LiveSource` / :func:`open_live`: a live robot as a
  :class:`~topolog.recording.source.Source`, so :class:`~topolog.recording.Recording` decodes live
  messages exactly as it decodes files.
* :mod:`.publish` (:class:`~topolog.live.publish.LiveAnnotations`): a real-time run's channels
  published as they are computed; :mod:`.pace`: the frame queue behind it (latency, queue length,
  ``--drop-when-late``); :mod:`.run`: ``topolog serve``, ``topolog live`` and
  ``annotate --realtime --live``.

The dependencies are the ``live`` extra (``pip install 'topolog[live]'``), imported only when a
server or client is made: importing this package needs neither.

>>> from topolog.live import open_live
>>> with open_live("ws://robot:8765") as rec:                      # doctest: +SKIP
...     for frame in rec.frames("/camera/image/compressed"):
...         ...
"""

from __future__ import annotations

from topolog.live.client import LiveClient, Message
from topolog.live.protocol import ChannelInfo
from topolog.live.server import LiveChannel, LiveServer
from topolog.live.source import LiveSource, open_live, topolog_topics

__all__ = ["ChannelInfo", "LiveChannel", "LiveClient", "LiveServer", "LiveSource", "Message",
           "open_live", "topolog_topics"]
