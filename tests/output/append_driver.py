"""A real append in its own process, for the fault-injection tests (run as a script).

usage: python append_driver.py LOG SEED [hold | OUTPUT]

Prints ``commit`` just before the sink commits (so a test can kill it at a random moment of the
commit), or with ``hold``, prints ``locked`` and keeps the lock until stdin closes. With
``OUTPUT``, writes the annotated copy there (overwriting it) instead of appending in place.
"""

from __future__ import annotations

import json
import random
import sys

from topolog.output import AnnotationSink

T0 = 1_700_000_000_000_000_000


def main() -> None:
    path, seed, rest = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    rng = random.Random(seed)  # not numpy: every interpreter start counts in these tests
    output = rest[0] if rest and rest != ["hold"] else None
    with AnnotationSink.open(path, output=output, force=True) as sink:
        if rest == ["hold"]:
            print("locked", flush=True)
            sys.stdin.read()
            return
        blob = sink.add_channel(
            "/topolog/cam/blob",
            message_encoding="application/octet-stream",
            schema_name="",
            schema_data=b"",
        )
        gist = sink.add_channel(
            "/topolog/cam/gist",
            schema_name="topolog.Test",
            schema_data=b'{"title": "topolog.Test", "type": "object"}',
        )
        # ~750 KB of incompressible payload: the tail and a later journal span several pieces.
        for i in range(60):
            t = T0 + i * 50_000_000
            sink.write(blob, t, rng.randbytes(12_500))
            sink.write(
                gist, t, json.dumps({"values": [rng.gauss(0, 1) for _ in range(4)]}).encode()
            )
        sink.set_metadata("topolog", {"version": "driver", "seed": str(seed)})
        print("commit", flush=True)


if __name__ == "__main__":
    main()
