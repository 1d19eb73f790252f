"""A rogue Zenoh client for the reliability tests and bench/soak.py: connected to a run's
router, it captures genuine traffic and publishes forgeries, garbage and replays on the
run's keys. Run it in a process of its own (``rogue_main``) so it competes like a stranger.
"""

from __future__ import annotations

import os
import time

import msgpack

from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys


def rogue_main(endpoint: str, run_id: str, n: int, stop, sent, *, mode: str = "mixed",
               insider_secret: bytes | None = None, pause: float = 0.002) -> None:
    """Until ``stop`` (an ``mp.Event``) is set, publish on every agent's state and ack key and
    on the grant key. ``mode="mixed"``: forgeries with a wrong key (valid layout), garbage,
    truncated and oversized copies of captured messages, an old schema, and verbatim replays
    of captured genuine states, grants and acks; with ``insider_secret`` (the run's key) also
    sealed messages that break the protocol (wrong sender, tick out of range, NaN, another run
    id, an unknown agent). ``mode="garbage"``: random bytes as fast as possible.
    ``sent`` (an ``mp.Value('q')``) counts the puts."""
    keys = Keys(run_id)
    wrong = codec.Codec(run_id, b"\x55" * 32)
    inside = codec.Codec(run_id, insider_secret) if insider_secret else None
    other = codec.Codec("another-run", insider_secret) if insider_secret else None
    with transport.open_client(endpoint) as s:
        captured: dict[str, list[bytes]] = {"state": [], "grant": [], "ack": []}
        subs = {"state": transport.subscriber(s, keys.all_states),
                "grant": transport.subscriber(s, keys.grant),
                "ack": transport.subscriber(s, keys.all_acks)}
        pubs = {i: (s.declare_publisher(keys.state(i)), s.declare_publisher(keys.ack(i))) for i in range(n)}
        grant = s.declare_publisher(keys.grant)
        count = 0
        r = 0
        while not stop.is_set():
            if mode == "garbage":
                for i in range(n):
                    pubs[i][0].put(os.urandom(48))
                    pubs[i][1].put(os.urandom(24))
                grant.put(os.urandom(16))
                count += 2 * n + 1
                if count % 1024 < 2 * n + 1:
                    with sent.get_lock():
                        sent.value = count
                if pause:
                    time.sleep(pause)
                continue
            for name, sub in subs.items():
                while (sample := sub.try_recv()) is not None:
                    lst = captured[name]
                    if len(lst) < 64:
                        lst.append((str(sample.key_expr), sample.payload.to_bytes()))
            r += 1
            for i in range(n):
                st_pub, ack_pub = pubs[i]
                fake = codec.State(run_id, i, r, r, (0.0, 0.0, 0.0, 1.0, 1.0, 1.0))
                st_pub.put(wrong.encode(fake))                               # spoofed
                st_pub.put(os.urandom(1 + r % 90))                           # garbage
                st_pub.put(msgpack.packb([1, 1, run_id, i, r, r] + [0.0] * 6))  # schema 1
                ack_pub.put(wrong.encode(codec.Ack(run_id, i, r, True, r)))
                count += 4
                if captured["state"]:
                    key, g = captured["state"][(r + i) % len(captured["state"])]
                    s.put(key, g)                                            # replay
                    s.put(key, g[:-3])                                       # truncated
                    s.put(key, g + bytes(200))                               # oversized
                    count += 3
                if inside is not None:
                    j = (i + 1) % n
                    st_pub.put(inside.encode(codec.State(run_id, j, r, 1, (0.0,) * 6)))
                    st_pub.put(inside.encode(codec.State(run_id, i, 10**9, 10**9, (0.0,) * 6)))
                    st_pub.put(_sealed_nan(inside, run_id, i, r))
                    st_pub.put(other.encode(codec.State("another-run", i, r, r, (0.0,) * 6)))
                    ack_pub.put(inside.encode(codec.Ack(run_id, n + 7, r, True, 1)))
                    ack_pub.put(inside.encode(codec.Ack(run_id, i, 10**9, True, 1)))
                    count += 6
            for name in ("grant", "ack"):                                    # replayed control
                if captured[name]:
                    s.put(*captured[name][r % len(captured[name])])
                    count += 1
            if inside is not None:
                grant.put(inside.encode(codec.Grant(run_id, 10**9, ())))    # a grant far ahead
                count += 1
            with sent.get_lock():
                sent.value = count
            if pause:
                time.sleep(pause)
        with sent.get_lock():
            sent.value = count


def _sealed_nan(cod: codec.Codec, run_id: str, i: int, r: int) -> bytes:
    """A State whose position is NaN, sealed with the run's key (``encode`` itself would
    pack it; the receiver must refuse it)."""
    body = codec.encode_body(codec.State(run_id, i, r, r, (float("nan"),) + (0.0,) * 5))
    return body + cod.tag(body)
