"""An agent's watch for the coordinator's ``Stop`` while its main thread waits elsewhere.

Under neighbour sync a node reads the grant key only now and then, and it may block on a
neighbour's tick note for a whole wait timeout. ``StopWatch`` is a second subscriber on the
grant key, polled by the node's ``bus.Watchdog``. A sealed ``Stop`` fails the node's wait
at once, so its record still reaches the partial record. Each poll reads at most
``STOP_BATCH`` payloads and skips foreign ones without counting them (the main subscriber
counts them).
"""

from __future__ import annotations

from zenform.runtime.wire import codec

#: the most payloads one poll of a ``StopWatch`` reads
STOP_BATCH = 1024


class StopWatch:
    """``bus.Presence``-shaped: ``try_recv()`` gives ``(key, stop)`` for a valid ``Stop``
    waiting on ``sub`` (a subscriber of ``key``), else None."""

    def __init__(self, sub, key: str, cod: codec.Codec, batch: int = STOP_BATCH):
        self.sub, self.key, self.cod, self.batch = sub, key, cod, int(batch)

    def try_recv(self) -> tuple[str, codec.Stop] | None:
        for _ in range(self.batch):
            payload = self.sub.try_recv()
            if payload is None:
                return None
            try:
                msg = self.cod.decode(payload)
            except codec.Rejected:
                continue
            if type(msg) is codec.Stop:
                return self.key, msg
        return None

    def undeclare(self) -> None:
        self.sub.undeclare()
