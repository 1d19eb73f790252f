"""An agent's watch for the coordinator's ``Stop`` while its main thread waits elsewhere.

Under neighbour sync an agent reads the grant key only at the start, every
``protocol.STOP_POLL_EVERY`` ticks and at the end; in between it may block on a neighbour's
tick note for a whole ``wait_timeout``. When the run is aborted (``Stop(ok=False)``) such an
agent would learn of it only once the coordinator's liveliness token goes, which is after the
coordinator's wait for the survivors' records (``protocol.PARTIAL_WAIT``): its record would
miss the partial record. ``StopWatch`` is a second subscriber on the grant key that the
node's ``bus.Watchdog`` polls like a presence channel (``Watchdog.watch``): a sealed ``Stop``
becomes an event, and the node's handler fails its wait at once.

Bounded: at most ``STOP_BATCH`` payloads are read per poll (a flood on the grant key cannot
hold the watchdog thread); foreign payloads are skipped without being counted (the main
grant subscriber, which gets the same payloads, counts them), so rejection counts do not
change.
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
