"""A loopback S3 server for the object-storage benches (moto's server mode, as the tests use).

``start()`` runs the server on 127.0.0.1 in a thread of this process and points the environment at
it (``AWS_ENDPOINT_URL`` and dummy credentials), so that topolog's s3fs client, spawned batch
workers and a Ray started afterwards all talk to it over HTTP. Needs ``moto[server]`` and
``s3fs`` (``pip install '.[test]'``).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any


def available() -> str | None:
    """Why the server cannot run here (a missing package), or None when it can."""
    try:
        import moto.server  # noqa: F401
        import s3fs  # noqa: F401
    except ImportError as error:
        return f"needs moto[server] and s3fs ({error.name} is missing)"
    return None


def start() -> tuple[Any, Any]:
    """Start the server; return ``(server, s3fs filesystem on it)``."""
    import s3fs
    from moto.server import ThreadedMotoServer

    logging.getLogger("werkzeug").disabled = True
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    os.environ.update(AWS_ENDPOINT_URL=f"http://{host}:{port}", AWS_ACCESS_KEY_ID="bench",
                      AWS_SECRET_ACCESS_KEY="bench", AWS_DEFAULT_REGION="us-east-1",
                      AWS_EC2_METADATA_DISABLED="true")
    return server, s3fs.S3FileSystem(skip_instance_cache=True)


def upload(fs: Any, files: list[Path], prefix: str) -> str:
    """Put ``files`` under ``s3://<prefix>/`` (the bucket is made); return the prefix URL."""
    bucket = prefix.split("/", 1)[0]
    if not fs.exists(bucket):
        fs.mkdir(bucket)
    for path in files:
        fs.put_file(str(path), f"{prefix}/{path.name}")
    return f"s3://{prefix}/"
