"""Loopback HTTP server for the viewer check (Python stdlib only).

Serves, on 127.0.0.1 only:
  /                   -> shell/index.html
  /shell/...          -> this folder's shell/
  /vendor/...         -> the npm install folder's node_modules/ (React UMD, studio-base bundle)
  /files/NAME         -> the files given on the command line (the MCAP, the layout)

Every file answers HTTP Range requests (206 + Content-Range, 416 when unsatisfiable) and carries
Accept-Ranges, Content-Length, ETag and CORS headers, as Studio's remote-file reader requires
(BrowserHttpReader: a plain GET that it aborts, then `Range: bytes=a-b` GETs).

Standalone, to look at a file in a browser of your own:
    python tools/viewer/serve.py FILE.mcap [--layout LAYOUT.json] [--port 8080] [--modules DIR]
"""

from __future__ import annotations

import argparse
import mimetypes
import os
import re
import sys
import threading
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHELL_DIR = HERE / "shell"

_RANGE = re.compile(r"^bytes=(\d*)-(\d*)$")
_INLINE_SOURCE_MAP = b"\n//# sourceMappingURL=data:"
_stripped_cache: dict[Path, tuple[int, bytes]] = {}
_stripped_lock = threading.Lock()


def _without_inline_source_map(path: Path) -> bytes | None:
    """Return a studio-base .js file's bytes without its trailing inline source map comment.

    The studio-base bundle carries ~60% of its bytes as inline source maps, which Chromium still
    has to scan; the code is unchanged. Kept in memory per path until the file's mtime changes.
    """
    mtime = path.stat().st_mtime_ns
    with _stripped_lock:
        hit = _stripped_cache.get(path)
        if hit and hit[0] == mtime:
            return hit[1]
    data = path.read_bytes()
    i = data.rfind(_INLINE_SOURCE_MAP)
    body = data[: i + 1] if i >= 0 else data
    with _stripped_lock:
        _stripped_cache[path] = (mtime, body)
    return body


_TYPES = {
    ".js": "text/javascript",
    ".mjs": "text/javascript",
    ".wasm": "application/wasm",
    ".json": "application/json",
    ".html": "text/html; charset=utf-8",
    ".mcap": "application/octet-stream",
    ".bag": "application/octet-stream",
    ".ttf": "font/ttf",
    ".woff2": "font/woff2",
    ".png": "image/png",
}


def _content_type(path: Path) -> str:
    return (
        _TYPES.get(path.suffix.lower())
        or mimetypes.guess_type(path.name)[0]
        or "application/octet-stream"
    )


def _safe_join(root: Path, rel: str) -> Path | None:
    candidate = (root / rel).resolve()
    try:
        candidate.relative_to(root.resolve())
    except ValueError:
        return None
    return candidate if candidate.is_file() else None


class ViewerServer(ThreadingHTTPServer):
    """HTTP server on 127.0.0.1 for the shell page, the npm modules and the given files.

    Parameters
    ----------
    files
        URL name -> file, served as ``/files/NAME``.
    modules
        The ``node_modules`` folder, served as ``/vendor/``.
    port
        Port to listen on; 0 picks a free one.
    log
        Called with each log line of the request handler; None logs nothing.

    Attributes
    ----------
    requests
        ``(method, path, status)`` of every request answered, in order.
    """

    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, files: dict[str, Path], modules: Path, port: int = 0, log=None):
        self.files = {name: Path(p).resolve() for name, p in files.items()}
        self.modules = Path(modules)
        self.requests: list[tuple[str, str, int]] = []  # (method, path, status)
        self.log_fn = log
        super().__init__(("127.0.0.1", port), _Handler)

    def handle_error(self, request, client_address):
        """Report a request's error as the base class does, unless the client dropped it."""
        # Studio aborts requests on purpose (its remote reader's first GET, cancelled reads).
        if isinstance(sys.exc_info()[1], (ConnectionResetError, BrokenPipeError)):
            return
        super().handle_error(request, client_address)

    @property
    def base_url(self) -> str:
        """URL of the server, ``http://127.0.0.1:PORT``."""
        return f"http://127.0.0.1:{self.server_address[1]}"

    def file_url(self, name: str) -> str:
        """Return the URL of the file served under `name` (a key of `files`)."""
        return f"{self.base_url}/files/{urllib.parse.quote(name)}"

    def start(self) -> ViewerServer:
        """Serve in a daemon thread; return the server, so ``ViewerServer(...).start()`` chains."""
        threading.Thread(target=self.serve_forever, name="viewer-http", daemon=True).start()
        return self


class _Handler(BaseHTTPRequestHandler):
    server: ViewerServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format, *args):  # noqa: A002 - stdlib signature
        if self.server.log_fn:
            self.server.log_fn(format % args)

    def _cors(self):
        self.send_header("Access-Control-Allow-Origin", "*")
        self.send_header("Access-Control-Allow-Methods", "GET, HEAD, OPTIONS")
        self.send_header("Access-Control-Allow-Headers", "Range, Content-Type")
        self.send_header(
            "Access-Control-Expose-Headers",
            "Accept-Ranges, Content-Range, Content-Length, ETag, Last-Modified",
        )

    def _resolve(self) -> Path | None:
        path = urllib.parse.unquote(urllib.parse.urlsplit(self.path).path)
        if path in ("/", "/index.html"):
            return SHELL_DIR / "index.html"
        if path.startswith("/shell/"):
            return _safe_join(SHELL_DIR, path[len("/shell/") :])
        if path.startswith("/vendor/"):
            return _safe_join(self.server.modules, path[len("/vendor/") :])
        if path.startswith("/files/"):
            return self.server.files.get(path[len("/files/") :])
        return None

    def _error(self, status: int, extra: dict[str, str] | None = None):
        body = f"{status}\n".encode()
        self.send_response(status)
        self._cors()
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.send_header("Content-Type", "text/plain")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)
        self.server.requests.append((self.command, self.path, status))

    def do_OPTIONS(self):  # noqa: N802 - stdlib naming
        self.send_response(204)
        self._cors()
        self.send_header("Content-Length", "0")
        self.end_headers()
        self.server.requests.append((self.command, self.path, 204))

    def do_HEAD(self):  # noqa: N802
        self.do_GET()

    def do_GET(self):  # noqa: N802
        path = self._resolve()
        if path is None or not path.is_file():
            self._error(404)
            return
        st = path.stat()
        body = None
        if path.suffix == ".js" and "studio-base" in path.parts:
            body = _without_inline_source_map(path)
        size = st.st_size if body is None else len(body)
        etag = f'"{st.st_mtime_ns:x}-{size:x}"'
        start, end, status = 0, size - 1, 200
        rng = self.headers.get("Range")
        if rng:
            m = _RANGE.match(rng.strip())
            if not m or (m.group(1) == "" and m.group(2) == ""):
                self._error(416, {"Content-Range": f"bytes */{size}"})
                return
            if m.group(1) == "":  # suffix range: last N bytes
                n = int(m.group(2))
                start, end = max(0, size - n), size - 1
            else:
                start = int(m.group(1))
                end = min(int(m.group(2)), size - 1) if m.group(2) else size - 1
            if start >= size or start > end:
                self._error(416, {"Content-Range": f"bytes */{size}"})
                return
            status = 206
        length = end - start + 1
        self.send_response(status)
        self._cors()
        self.send_header("Accept-Ranges", "bytes")
        self.send_header("Content-Type", _content_type(path))
        self.send_header("Content-Length", str(length))
        self.send_header("ETag", etag)
        self.send_header("Cache-Control", "no-store")
        if status == 206:
            self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
        self.end_headers()
        self.server.requests.append((self.command, self.path, status))
        if self.command == "HEAD":
            return
        try:
            if body is not None:
                self.wfile.write(body[start : end + 1])
                return
            with open(path, "rb") as f:
                f.seek(start)
                remaining = length
                while remaining > 0:
                    chunk = f.read(min(1 << 20, remaining))
                    if not chunk:
                        break
                    self.wfile.write(chunk)
                    remaining -= len(chunk)
        except (BrokenPipeError, ConnectionResetError):
            # Studio opens the remote file with a GET that it aborts as soon as headers arrive.
            self.close_connection = True


def main(argv: list[str] | None = None) -> int:
    """Serve a file (and a layout) and print the URL that opens it in the shell, until Ctrl-C.

    Parameters
    ----------
    argv
        Command-line arguments; None reads ``sys.argv``.

    Returns
    -------
    int
        Exit status: 0 after Ctrl-C, 2 when the npm modules are not installed.
    """
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("file", type=Path, help="an .mcap (or .bag) file")
    ap.add_argument(
        "--layout", type=Path, help="a Foxglove layout JSON (output of `topolog layout`)"
    )
    ap.add_argument("--port", type=int, default=8080)
    ap.add_argument(
        "--modules",
        type=Path,
        default=Path(os.environ.get("TOPOLOG_VIEWER_CACHE", "/tmp/topolog-viewer-cache"))
        / "node_modules",
        help="node_modules with react, react-dom and @foxglove/studio-base (check.py installs it)",
    )
    args = ap.parse_args(argv)
    if not (args.modules / "@foxglove/studio-base/assets/index.js").is_file():
        print(
            f"serve.py: {args.modules} lacks @foxglove/studio-base; run tools/viewer/check.py once",
            file=sys.stderr,
        )
        return 2
    files = {args.file.name: args.file}
    if args.layout:
        files[args.layout.name] = args.layout
    srv = ViewerServer(files, args.modules, args.port, log=lambda m: print(m, file=sys.stderr))
    q = {"mcap": srv.file_url(args.file.name)}
    if args.layout:
        q["layout"] = srv.file_url(args.layout.name)
    print(f"{srv.base_url}/?{urllib.parse.urlencode(q)}")
    try:
        srv.serve_forever()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
