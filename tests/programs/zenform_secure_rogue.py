"""The attackers of the secured netns run (tests/deploy/test_secure_netns.py), one process
of their own (started in a network namespace of its own with ``ip netns exec``):

    python zenform_secure_rogue.py CERT_DIR STRANGER_DIR ENDPOINT RUN_ID STOP_FILE MAX_S

1. a client without a certificate, and one with a certificate of another CA (same common
   name, ``host-h0``), try to open a session on the mTLS router: both must be refused;
2. until STOP_FILE exists (at most MAX_S s), every 5 ms: ``agent-1``'s certificate puts on
   agent 0's state key and the grant key of the run, ``host-h0``'s on the grant key and on
   host h1's plane (all ``FORBIDDEN...``: the router's access control must drop them); each
   also puts one ``ALLOWED...`` marker on a key its certificate may use (the observer sees
   those, so the forbidden puts did leave the client); and ``host-h0`` (whose certificate
   may put on every follower's keys) puts states sealed with another run key on every
   follower's state key (the receivers must reject them: ``mac``).

Prints one JSON line: what was refused and how many puts of each kind were made.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import zenoh

from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys

PAUSE = 0.005
N = 4


def _config(cert_dir: Path, name: str, *, cert: Path | None = None, key: Path | None = None,
            no_cert: bool = False) -> zenoh.Config:
    conf = json.loads((cert_dir / f"{name}.json5").read_text())
    tls = conf["transport"]["link"]["tls"]
    if no_cert:
        tls.pop("connect_certificate")
        tls.pop("connect_private_key")
    elif cert is not None:
        tls["connect_certificate"], tls["connect_private_key"] = str(cert), str(key)
    conf["connect"]["timeout_ms"] = 3000
    conf["connect"]["exit_on_failure"] = True
    return zenoh.Config.from_json5(json.dumps(conf))


def refused(conf: zenoh.Config) -> str | None:
    """The error opening a session with ``conf`` gave, or None if it opened (and is closed)."""
    try:
        session = zenoh.open(conf)
    except Exception as exc:  # zenoh.ZError
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    session.close()
    return None


def main(argv: list[str]) -> int:
    cert_dir, stranger, endpoint, run_id, stop_file, max_s = argv
    cert_dir, stranger, stop_file = Path(cert_dir), Path(stranger), Path(stop_file)
    out = {"endpoint": endpoint,
           "no_cert": refused(_config(cert_dir, "host-h0", no_cert=True)),
           "other_ca": refused(_config(cert_dir, "host-h0", cert=stranger / "host-h0.pem",
                                       key=stranger / "host-h0.key"))}
    keys = Keys(run_id)
    wrong = codec.Codec(run_id, os.urandom(32))           # another run's key
    counts = {"forbidden": 0, "allowed": 0, "mac": 0}
    with zenoh.open(_config(cert_dir, "agent-1")) as a1, zenoh.open(_config(cert_dir, "host-h0")) as h0:
        stop_file.with_name("rogue-ready").touch()        # the test starts the run now
        deadline = time.monotonic() + float(max_s)
        r = 0
        while not stop_file.exists() and time.monotonic() < deadline:
            r += 1
            for session, key in ((a1, keys.state(0)), (a1, keys.grant), (h0, keys.grant),
                                 (h0, "zenform/_hosts/h1/out")):
                session.put(key, b"FORBIDDEN %d" % r + os.urandom(40))
                counts["forbidden"] += 1
            a1.put("zenform/probe/agent/1/state", b"ALLOWED agent-1")
            h0.put("zenform/probe/agent/0/state", b"ALLOWED host-h0")
            counts["allowed"] += 2
            for i in range(N):
                h0.put(keys.state(i), wrong.encode(codec.State(run_id, i, r, r, (0.0, 0.0, 0.0, 1.0, 1.0, 1.0))))
                counts["mac"] += 1
            time.sleep(PAUSE)
    out["puts"] = counts
    out["rounds"] = r
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
