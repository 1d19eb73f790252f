"""The keys the nodes of one process hear: each fed once per session, each sample decoded once.

A node hears every neighbour's state key, and under neighbour sync its tick-note key. In a
process hosting several followers (scale mode) one key is often heard by several of them
(on a ring every follower is heard by two mates). ``Feeds`` declares one feed per key for
the whole process and hands each sample to every listening node's ``bus.Inbox`` as one
shared item ``[key, sample, message]``. The first node that reads it decodes it
(``opened``, on the node's own thread: the receiving thread only queues) and leaves the
message, or the ``codec.Rejected`` its decoding raised, for the others. Each node still
admits what it reads and counts it, rejections too, as its own (``inbound.Inbound``): what
it would have decoded itself is exactly what it finds, since the nodes of one process share
the run's id and secret. A node alone in its process reads its bare samples.
"""

from __future__ import annotations

from collections.abc import Callable

from zenform.runtime.transport.bus import Transport
from zenform.runtime.wire import codec


class Feeds:
    """One feed per key (on the transport that first asked for it), fanned out to every
    ``put`` that asked for the key. ``shared=False`` (a node alone in its process): each
    ``put`` gets the bare samples (no item to make on the receiving thread)."""

    def __init__(self, shared: bool = True):
        self.shared = shared
        self._fans: dict[str, tuple[Transport, list[Callable]]] = {}

    def feed(self, transport: Transport, key: str, put: Callable[[object], None]) -> None:
        """Have ``put([key, sample, None])`` (or ``put(sample)``, unshared) called for every
        sample on ``key`` (on the receiving thread: ``put`` must be quick and never block)."""
        if not self.shared:
            transport.feed(key, put)
            return
        fan = self._fans.get(key)
        if fan is not None:
            if fan[0] is not transport:
                raise ValueError(f"{key} is fed on one transport")
            fan[1].append(put)
            return
        puts = [put]
        self._fans[key] = (transport, puts)
        transport.feed(key, _deliverer(key, puts))


def _deliverer(key: str, puts: list[Callable]):
    """The feed's callback: one item, to each listener's ``put`` (C methods: no frame)."""
    def deliver(sample) -> None:
        item = [key, sample, None]
        for put in puts:
            put(item)
    return deliver


def key_of(item) -> str:
    """The key a ``Feeds`` item (or bare sample) came on."""
    return item[0] if type(item) is list else str(item.key_expr)


def opened(item, decode: Callable[[bytes, int], object], limit: int):
    """The message of a ``Feeds`` item (or bare sample): decoded (``decode``, up to ``limit``
    bytes) by the first reader and kept in the item for the others; a message or
    ``codec.Rejected``."""
    if type(item) is not list:
        return _decoded(item, decode, limit)
    msg = item[2]
    if msg is None:
        msg = _decoded(item[1], decode, limit)
        item[1], item[2] = None, msg
    return msg


def _decoded(sample, decode: Callable[[bytes, int], object], limit: int):
    try:
        return decode(sample.payload.to_bytes(), limit)
    except codec.Rejected as exc:
        return exc
