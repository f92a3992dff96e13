"""Let Foxglove Studio 1.48 talk to a Foxglove SDK server: rename the WebSocket subprotocol.

Studio 1.48 (the last open-source Studio) offers only ``foxglove.websocket.v1``; servers built on
foxglove-sdk (0.30: ``topolog serve``, foxglove_bridge 3.x) accept only ``foxglove.sdk.v1`` and
answer HTTP 400 to anything else, though both names mean the same protocol v1. This loopback TCP
proxy rewrites the name in the client's upgrade request and back in the server's answer, then
relays bytes unchanged (the handshake's accept key does not depend on the subprotocol).

    python tools/viewer/wsproxy.py --listen 8798 --to 127.0.0.1:8799

Only the viewer check needs it; it is no part of topolog.
"""

from __future__ import annotations

import argparse
import asyncio

CLIENT_NAME, SERVER_NAME = b"foxglove.websocket.v1", b"foxglove.sdk.v1"


async def _pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    try:
        while data := await reader.read(1 << 16):
            writer.write(data)
            await writer.drain()
    except (ConnectionError, asyncio.IncompleteReadError):
        pass
    finally:
        writer.close()


async def _head(reader: asyncio.StreamReader) -> bytes:
    return await reader.readuntil(b"\r\n\r\n")


def _rename(head: bytes, old: bytes, new: bytes) -> bytes:
    lines = head.split(b"\r\n")
    for i, line in enumerate(lines):
        if line.lower().startswith(b"sec-websocket-protocol:"):
            lines[i] = line.replace(old, new)
    return b"\r\n".join(lines)


def serve(listen: int, host: str, port: int) -> None:
    """Relay connections on a loopback port to a Foxglove SDK server, renaming the subprotocol.

    Runs until interrupted.

    Parameters
    ----------
    listen
        The port to listen on, on 127.0.0.1.
    host, port
        The Foxglove SDK server.
    """

    async def handle(client_r: asyncio.StreamReader, client_w: asyncio.StreamWriter) -> None:
        try:
            server_r, server_w = await asyncio.open_connection(host, port)
        except OSError:
            client_w.close()
            return
        try:
            server_w.write(_rename(await _head(client_r), CLIENT_NAME, SERVER_NAME))
            client_w.write(_rename(await _head(server_r), SERVER_NAME, CLIENT_NAME))
        except (ConnectionError, asyncio.IncompleteReadError, asyncio.LimitOverrunError):
            client_w.close()
            server_w.close()
            return
        await asyncio.gather(_pipe(client_r, server_w), _pipe(server_r, client_w))

    async def main() -> None:
        server = await asyncio.start_server(handle, "127.0.0.1", listen)
        async with server:
            await server.serve_forever()

    asyncio.run(main())


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--listen", type=int, required=True, help="loopback port to listen on")
    ap.add_argument("--to", required=True, help="HOST:PORT of the Foxglove SDK server")
    args = ap.parse_args()
    to_host, _, to_port = args.to.rpartition(":")
    serve(args.listen, to_host or "127.0.0.1", int(to_port))
