"""A process without the run secret that forges liveliness tokens (tests/runtime/
test_forged_liveliness.py): every agent's ``alive``, ``alive/control`` and ``ready`` token
and the coordinator's, declared at once and then, until ``stop``, each token dropped and
declared again in turn (so the run sees forged tokens appear and go, before and during it)."""

from __future__ import annotations

import time

from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire.keys import Keys


def forged_keys(run_id: str, n: int) -> list[str]:
    keys = Keys(run_id)
    out = [keys.alive_coordinator]
    for i in range(n):
        out += [keys.alive_agent(i), keys.alive_control(i), keys.ready_agent(i)]
    return out


def forger_main(endpoint: str, run_id: str, n: int, stop, declared, cycles, *,
                flicker: float = 0.02) -> None:
    """Declare every forged token, set ``declared`` (an ``mp.Event``), then flicker them one
    at a time every ``flicker`` s until ``stop``; ``cycles`` (``mp.Value('q')``) counts drops."""
    names = forged_keys(run_id, n)
    with transport.open_client(endpoint) as s:
        live = s.liveliness()
        tokens = {k: live.declare_token(k) for k in names}
        time.sleep(0.3)             # let the router spread them before anyone starts
        declared.set()
        r = 0
        while not stop.wait(flicker):
            k = names[r % len(names)]
            tokens[k].undeclare()
            tokens[k] = live.declare_token(k)
            r += 1
            with cycles.get_lock():
                cycles.value = r
        for t in tokens.values():
            t.undeclare()


def hello_flood_main(endpoint: str, run_id: str, n: int, stop, ready, pause: float = 0.0) -> None:
    """Until ``stop``: every agent's ``Hello``, sealed with a wrong key, every ``pause`` s
    (0: as fast as it goes)."""
    from zenform.runtime.wire import codec
    keys, wrong = Keys(run_id), codec.Codec(run_id, b"\x55" * 32)
    with transport.open_client(endpoint) as s:
        pubs = [(transport.publisher(s, keys.hello(i)), wrong.encode(codec.Hello(run_id, i)))
                for i in range(n)]
        ready.set()
        while not stop.is_set():
            for pub, payload in pubs:
                pub.put(payload)
            if pause:
                time.sleep(pause)
