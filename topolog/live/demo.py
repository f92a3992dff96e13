"""Republish an MCAP log live through :class:`~topolog.live.LiveServer`, at its own pace.

    python -m topolog.live.demo [--host H] [--port 8765] [--speed 1] [--loop] [--wait]
                                [--topic T ...] LOG.mcap

Every channel of the log (or the ``--topic`` ones) is advertised with its schema; messages go out
in log-time order, each when ``(log time - first log time) / speed`` seconds have passed, with its
original log time (``--loop`` replays the log again and again, each pass shifted by the log's
duration so time keeps growing). A stand-in robot for ``topolog live`` and
``topolog.live.open_live``; ``topolog serve`` republishes a log *with* its places.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Collection
from pathlib import Path
from typing import Any

from topolog.errors import TopologError
from topolog.live.server import LiveChannel, LiveServer

log = logging.getLogger(__name__)

#: Seconds the server stays up after the last message (closing drops what is still queued).
_LINGER_S = 1.0


def advertise(server: LiveServer, path: Path,
              topics: Collection[str] | None = None) -> dict[int, LiveChannel]:
    """Add a channel to ``server`` for every channel of the log's summary (or of ``topics``).

    Returns
    -------
    dict of int to LiveChannel
        By the log's channel id; empty when the log has no summary (channels are then added as
        :func:`replay` meets them).
    """
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    out: dict[int, LiveChannel] = {}
    if summary is None:
        return out
    for cid, channel in sorted(summary.channels.items()):
        if topics and channel.topic not in topics:
            continue
        out[cid] = _add(server, channel, summary.schemas.get(channel.schema_id))
    return out


def _add(server: LiveServer, channel: Any, schema: Any) -> LiveChannel:
    return server.add_channel(channel.topic, message_encoding=channel.message_encoding,
                              schema_name=schema.name if schema else "",
                              schema_encoding=schema.encoding if schema else "",
                              schema=schema.data if schema else b"")


def replay(server: LiveServer, path: Path, *, speed: float = 1.0, loop: bool = False,
           topics: Collection[str] | None = None, passes: int | None = None,
           channels: dict[int, LiveChannel] | None = None) -> int:
    """Publish a log's messages through ``server`` at their pace (``speed`` times faster).

    Parameters
    ----------
    server : LiveServer
    path : Path
        An MCAP file.
    speed : float
        Pace factor (2: twice as fast); 0 or less: as fast as possible.
    loop : bool
        Start again at the end, for ever (or ``passes`` times).
    topics : collection of str, optional
        Only these topics (default: all).
    passes : int, optional
        With ``loop``: stop after this many passes.
    channels : dict, optional
        What :func:`advertise` returned (else channels are added as they are met).

    Returns
    -------
    int
        Messages published.
    """
    from mcap.reader import make_reader

    channels = {} if channels is None else channels
    published = done = offset = 0
    while True:
        first = last = -1
        wall0 = time.monotonic()
        with open(path, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages(
                    topics=list(topics) if topics else None, log_time_order=True):
                live = channels.get(channel.id)
                if live is None:
                    live = channels[channel.id] = _add(server, channel, schema)
                if first < 0:
                    first = message.log_time
                last = message.log_time
                if speed > 0:
                    wait = wall0 + (message.log_time - first) / 1e9 / speed - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                live.publish(message.log_time + offset, message.data)
                published += 1
        done += 1
        if not loop or first < 0 or (passes is not None and done >= passes):
            return published
        # the next pass goes on one mean message period after this one ended
        offset += last - first + max(1, (last - first) * done // max(1, published))


def main(argv: list[str] | None = None) -> int:
    """Run the demo server until the log ends (or Ctrl-C with ``--loop``)."""
    ap = argparse.ArgumentParser(prog="python -m topolog.live.demo",
                                 description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("log", type=Path, help="MCAP file to republish")
    ap.add_argument("--host", default="127.0.0.1", help="interface (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0: any)")
    ap.add_argument("--speed", type=float, default=1.0,
                    help="pace factor (default 1: real time; 0: as fast as possible)")
    ap.add_argument("--loop", action="store_true", help="replay the log for ever")
    ap.add_argument("--wait", action="store_true",
                    help="start publishing when the first client subscribes")
    ap.add_argument("--topic", action="append", help="republish only this topic (repeatable)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    if not args.log.is_file():
        print(f"topolog.live.demo: {args.log}: no such file", file=sys.stderr)
        return 2
    try:
        with LiveServer(args.host, args.port, name=f"topolog demo: {args.log.name}") as server:
            channels = advertise(server, args.log, args.topic)
            print(f"serving {args.log} ({len(channels)} channels) on {server.url}", flush=True)
            if args.wait:
                print("waiting for a subscriber", flush=True)
                server.wait_for_subscribers(1)
            n = replay(server, args.log, speed=args.speed, loop=args.loop, topics=args.topic,
                       channels=channels)
            print(f"published {n} messages", flush=True)
            time.sleep(_LINGER_S)  # the SDK sends from its own queues: let them drain
    except TopologError as error:
        print(f"topolog.live.demo: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
