"""An in-process ``bus.Transport``: threads and queues, no network, for tests.

There is one ``Hub`` per traffic plane, and every participant opens its own
``MemoryTransport`` on it (``hub.transport()``). Keys match chunk by chunk, as in Zenoh
(``*`` matches one chunk). Each subscriber is a FIFO queue, and presence subscribers get
the tokens already declared first, as with Zenoh's ``history=True``. A hub counts what is
put on it (``sent``). With ``tap=True`` it also keeps every ``(key, payload)`` for a test.
"""

from __future__ import annotations

import queue
import threading


def matches(pattern: str, key: str) -> bool:
    """Whether ``key`` matches ``pattern`` (``*``: any one chunk)."""
    p, k = pattern.split("/"), key.split("/")
    return len(p) == len(k) and all(a == "*" or a == b for a, b in zip(p, k))


class _Queue:
    """A subscriber or a presence channel: a FIFO queue on one key expression."""

    def __init__(self, hub: Hub, owner: MemoryTransport, pattern: str, kind: str):
        self.hub, self.owner, self.pattern, self.kind = hub, owner, pattern, kind
        self.q: queue.SimpleQueue = queue.SimpleQueue()

    def recv(self):
        return self.q.get()

    def try_recv(self):
        try:
            return self.q.get_nowait()
        except queue.Empty:
            return None

    def undeclare(self) -> None:
        self.hub.remove(self)


class _Feed(_Queue):
    """A feed (``bus.Transport.feed``): each message handed to ``put`` as a sample."""

    def __init__(self, hub: Hub, owner: MemoryTransport, pattern: str, put):
        super().__init__(hub, owner, pattern, "data")
        self.q = _Call(put, pattern)  # type: ignore[assignment]  # the hub only calls q.put on a feed


class _Call:
    __slots__ = ("put",)

    def __init__(self, put, key: str):
        self.put = lambda payload: put(_Sample(key, payload))


class _Payload(bytes):
    def to_bytes(self) -> bytes:
        return bytes(self)


class _Sample:
    """What a Zenoh sample offers a feed: ``key_expr`` and ``payload.to_bytes()``."""

    __slots__ = ("key_expr", "payload")

    def __init__(self, key: str, payload: bytes):
        self.key_expr, self.payload = key, _Payload(payload)


class _Publisher:
    __slots__ = ("_hub", "_key")

    def __init__(self, hub: Hub, key: str):
        self._hub, self._key = hub, key

    def put(self, payload: bytes) -> None:
        self._hub.put(self._key, bytes(payload))


class _Token:
    def __init__(self, hub: Hub, owner: MemoryTransport, key: str):
        self.hub, self.owner, self.key, self.live = hub, owner, key, True

    def undeclare(self) -> None:
        self.hub.withdraw(self)


class Hub:
    """The shared medium of one in-process run."""

    def __init__(self, tap: bool = False):
        self._lock = threading.Lock()
        self._queues: list[_Queue] = []
        self._tokens: list[_Token] = []
        self.sent = {"messages": 0, "payload_bytes": 0}
        self.tapped: list[tuple[str, bytes]] | None = [] if tap else None

    def transport(self) -> MemoryTransport:
        return MemoryTransport(self)

    def add(self, q: _Queue) -> _Queue:
        with self._lock:
            if q.kind == "presence":
                for t in self._tokens:
                    if matches(q.pattern, t.key):
                        q.q.put((t.key, True))
            self._queues.append(q)
        return q

    def remove(self, q: _Queue) -> None:
        with self._lock:
            if q in self._queues:
                self._queues.remove(q)

    def put(self, key: str, payload: bytes, only: MemoryTransport | None = None) -> None:
        with self._lock:
            if only is None:
                self.sent["messages"] += 1
                self.sent["payload_bytes"] += len(payload)
                if self.tapped is not None:
                    self.tapped.append((key, payload))
            for q in self._queues:
                if q.kind == "data" and (only is None or q.owner is only) and matches(q.pattern, key):
                    q.q.put(payload)

    def declare(self, t: _Token) -> _Token:
        with self._lock:
            self._tokens.append(t)
            self._announce(t.key, True)
        return t

    def withdraw(self, t: _Token) -> None:
        with self._lock:
            if t.live:
                t.live = False
                self._tokens.remove(t)
                self._announce(t.key, False)

    def _announce(self, key: str, alive: bool) -> None:
        for q in self._queues:
            if q.kind == "presence" and matches(q.pattern, key):
                q.q.put((key, alive))

    def close(self, owner: MemoryTransport) -> None:
        for t in [t for t in self._tokens if t.owner is owner]:
            self.withdraw(t)
        with self._lock:
            self._queues = [q for q in self._queues if q.owner is not owner]


class MemoryTransport:
    """One participant on a ``Hub`` (``bus.Transport``)."""

    def __init__(self, hub: Hub):
        self.hub = hub

    def __enter__(self) -> MemoryTransport:
        return self

    def __exit__(self, *exc) -> None:
        self.hub.close(self)

    def subscriber(self, key: str) -> _Queue:
        return self.hub.add(_Queue(self.hub, self, key, "data"))

    def feed(self, key: str, put) -> None:
        self.hub.add(_Feed(self.hub, self, key, put))

    def publisher(self, key: str) -> _Publisher:
        return _Publisher(self.hub, key)

    def token(self, key: str) -> _Token:
        return self.hub.declare(_Token(self.hub, self, key))

    def presence(self, key: str) -> _Queue:
        return self.hub.add(_Queue(self.hub, self, key, "presence"))

    def wake(self, key: str, payload: bytes) -> None:
        self.hub.put(key, payload, only=self)

    def connected(self) -> bool:
        return True
