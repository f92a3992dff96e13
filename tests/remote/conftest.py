"""An S3-compatible server on 127.0.0.1 for the object-storage tests (moto's server mode).

It runs in this process (a thread); the clients under test reach it over HTTP through the real
s3fs client, as they would reach S3: ``AWS_ENDPOINT_URL`` points at it and dummy credentials are
set in the environment, which the batch's spawned workers inherit. The tests skip, saying why,
where moto or s3fs is not installed (``pip install '.[test]'`` installs both).
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest

#: what the server's clients need in their environment (besides the endpoint)
ENVIRONMENT = {
    "AWS_ACCESS_KEY_ID": "topolog-test",
    "AWS_SECRET_ACCESS_KEY": "topolog-test",
    "AWS_DEFAULT_REGION": "us-east-1",
    "AWS_EC2_METADATA_DISABLED": "true",  # no credential lookups on a metadata service
}


@dataclass
class S3:
    """The running server: its endpoint, an s3fs filesystem on it, and a fresh bucket per test."""

    endpoint: str
    fs: Any
    bucket: str = ""

    def url(self, key: str) -> str:
        """Return ``s3://<bucket>/<key>``."""
        return f"s3://{self.bucket}/{key}"


@pytest.fixture(scope="session")
def s3_server() -> Iterator[S3]:
    moto_server = pytest.importorskip("moto.server", reason="needs moto[server] (the test extra)")
    s3fs = pytest.importorskip("s3fs", reason="needs s3fs (the remote and test extras)")
    # the server's request log would go to whatever stderr a CliRunner had swapped in
    logging.getLogger("werkzeug").disabled = True
    server = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    endpoint = f"http://{host}:{port}"
    saved = {k: os.environ.get(k) for k in [*ENVIRONMENT, "AWS_ENDPOINT_URL"]}
    os.environ.update(ENVIRONMENT, AWS_ENDPOINT_URL=endpoint)
    try:
        yield S3(endpoint, s3fs.S3FileSystem(skip_instance_cache=True))
    finally:
        server.stop()
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


_buckets: list[str] = []


@pytest.fixture(autouse=True)
def _root_handlers() -> Iterator[None]:
    """Put back the root logger's handlers: a CLI run points one at its runner's closed stderr."""
    saved = logging.getLogger().handlers[:]
    yield
    logging.getLogger().handlers[:] = saved


@pytest.fixture
def s3(s3_server: S3, request: pytest.FixtureRequest) -> S3:
    """Return the server, with an empty bucket named after the test."""
    _buckets.append(request.node.name)
    name = f"t{len(_buckets)}-" + re.sub(r"[^a-z0-9]+", "-", request.node.name.lower())[:50]
    name = name.strip("-")
    s3_server.fs.mkdir(name)
    s3_server.bucket = name
    return s3_server
