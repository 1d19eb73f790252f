"""The seam between the runtime and the network: the ``Transport`` protocol and its helpers.

``Transport`` is one participant's session: publishers, FIFO subscribers and feeds on key
expressions, liveliness tokens and presence events, and a process-local wake-up.
``Planes`` holds a participant's two sessions, control and clock. ``Inbox`` is one queue
fed by keys on either plane, and ``Watchdog`` puts a deadline on a blocking receive or an
``Inbox`` wait. The implementations are ``zenoh_transport`` and ``memory``.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from zenform.runtime.errors import TransportError
from zenform.runtime.wire import codec


class Subscriber(Protocol):
    def recv(self) -> bytes:
        """The next payload (blocks)."""

    def try_recv(self) -> bytes | None:
        """The next payload, or None if nothing waits."""

    def undeclare(self) -> None: ...


class Publisher(Protocol):
    def put(self, payload: bytes) -> None: ...


class Presence(Protocol):
    """Liveliness events on a key expression (with history): ``(key, alive)``."""

    def try_recv(self) -> tuple[str, bool] | None: ...

    def undeclare(self) -> None: ...


class Token(Protocol):
    def undeclare(self) -> None: ...


class Watched(Protocol):
    """What a ``Watchdog`` polls: ``try_recv()`` gives ``(key, event)`` or None (a
    ``Presence``'s event: whether the token is alive)."""

    def try_recv(self) -> tuple[str, Any] | None: ...


class Waker(Protocol):
    """Whoever can wake a wait on a key: a ``Transport`` or ``Planes``."""

    def wake(self, key: str, payload: bytes) -> None: ...


class Transport(Protocol):
    """One participant of a run (a session); used in a ``with`` block."""

    def subscriber(self, key: str) -> Subscriber: ...

    def feed(self, key: str, put: Callable[[object], None]) -> None:
        """Call ``put(sample)`` for every message on ``key``, on the receiving thread (``put``
        must be quick and never block; it lives as long as the session). A sample has
        ``key_expr`` (``str()`` of it: the key) and ``payload.to_bytes()``."""

    def publisher(self, key: str) -> Publisher: ...

    def token(self, key: str) -> Token:
        """Declare a liveliness token (present until undeclared or the session ends)."""

    def presence(self, key: str) -> Presence:
        """Liveliness events of the tokens matching ``key``, present ones first."""

    def wake(self, key: str, payload: bytes) -> None:
        """Put ``payload`` on ``key`` for this participant's own subscribers only."""

    def connected(self) -> bool:
        """Whether a client still reaches its router (other kinds: True)."""

    def __enter__(self) -> Transport: ...

    def __exit__(self, *exc) -> None: ...


#: the two traffic planes (``Planes``; ``traffic.json``'s ``planes``)
CONTROL, CLOCK = "control", "clock"
PLANES = (CONTROL, CLOCK)


class Planes:
    """One participant's ``control`` and ``clock`` transports, entered and left together
    (the same transport twice: one session carries both planes, the old layout)."""

    def __init__(self, control: Transport, clock: Transport):
        self.control, self.clock = control, clock
        self.split = control is not clock
        self._stack: contextlib.ExitStack | None = None

    def distinct(self) -> list[Transport]:
        return [self.control, self.clock] if self.split else [self.clock]

    def __enter__(self) -> Planes:
        with contextlib.ExitStack() as stack:
            for t in self.distinct():
                stack.enter_context(t)
            self._stack = stack.pop_all()
        return self

    def __exit__(self, *exc) -> None:
        if self._stack is not None:
            self._stack.close()

    def wake(self, key: str, payload: bytes) -> None:
        """Wake a wait on ``key``, whichever plane its subscriber is on."""
        for t in self.distinct():
            t.wake(key, payload)

    def connected(self) -> bool:
        return all(t.connected() for t in self.distinct())


#: an ``Inbox`` holding more than this many messages fails the wait (``InboxOverflow``)
INBOX_CAPACITY = 1 << 16


class Inbox:
    """One receiver's queue of samples, fed by any number of keys on any transports
    (``Transport.feed(key, inbox.put)``), in arrival order; read with ``Watchdog.next`` (a
    deadline) or ``try_get``.

    ``put`` is the queue's own (C) method, so a sample costs the receiving thread no Python
    frame; the price is that the feed cannot wait when the queue is full. The reader checks
    the size instead (``check``, before every wait and drain): past ``capacity`` it fails
    with ``InboxOverflow`` (a flood faster than the node reads), where a full FIFO channel
    would stall the session's receive thread. ``wake`` puts ``None``, which ends a blocked
    ``get``.
    """

    def __init__(self, capacity: int = INBOX_CAPACITY):
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self.capacity = int(capacity)
        self.put, self.get, self.empty = self._q.put, self._q.get, self._q.empty

    def try_get(self):
        """The next sample, or None if nothing waits (or a wake-up was next)."""
        try:
            return self._q.get_nowait()
        except queue.Empty:
            return None

    def check(self, who: str = "") -> None:
        """Raise ``InboxOverflow`` if more than ``capacity`` messages wait (``who``: the
        reader, for the message)."""
        if self._q.qsize() > self.capacity:
            raise InboxOverflow(f"{who}{': ' if who else ''}more than {self.capacity} messages wait "
                                "to be read (a flood?)")

    def wake(self) -> None:
        self._q.put(None)


class InboxOverflow(TransportError):
    """More messages wait in a node's ``Inbox`` than its capacity (a flood)."""


def as_planes(bus) -> Planes:
    """``bus`` as ``Planes``: itself, or one transport carrying both planes."""
    return bus if isinstance(bus, Planes) else Planes(bus, bus)


class Borrowed:
    """A view of an open ``Transport`` that entering and leaving leave open: the session
    belongs to whoever opened it (a process's sessions shared by its followers)."""

    def __init__(self, transport: Transport):
        self._t = transport
        self.subscriber, self.feed, self.publisher = transport.subscriber, transport.feed, transport.publisher
        self.token, self.presence, self.wake, self.connected = (transport.token, transport.presence,
                                                                transport.wake, transport.connected)

    def __enter__(self) -> Borrowed:
        return self

    def __exit__(self, *exc) -> None:
        pass


def borrowed(planes: Planes) -> Planes:
    """``planes`` as a non-closing view (``Borrowed``), one plane or two as ``planes`` has."""
    control = Borrowed(planes.control)
    return Planes(control, Borrowed(planes.clock) if planes.split else control)


class Watchdog:
    """Bounded ``recv`` on subscribers and ``Inbox`` waits, and a thread that watches
    presence channels.

    ``next(inbox, deadline)`` returns the next sample of an ``Inbox`` (wake-ups skipped), or
    ``None`` once ``deadline`` has passed, or raises a reported failure (``InboxOverflow``
    when the inbox is past its capacity).
    ``recv(sub, key, deadline)`` returns the next valid message (decoded by ``codec``, a
    ``codec.Codec``; anything it rejects is counted by kind and skipped), or ``None`` once
    ``deadline`` (a ``time.monotonic()`` value) has passed; if a failure was reported
    (``fail``), it raises that failure instead. ``watch(presence, handler)`` has
    ``handler(key, alive)`` called on the watchdog thread for every event; it may call
    ``fail``. The thread wakes a blocked ``recv`` with a process-local ``Wake`` on its key.
    """

    def __init__(self, bus: Waker, codec_: codec.Codec, *, poll: float = 0.02, ticker: Ticker | None = None):
        self._bus = bus
        self._ticker = ticker
        self.codec = codec_
        self._wake = codec_.encode(codec.WAKE)
        self._poll = poll
        self._wait: tuple[int, str | Inbox, float] | None = None
        self._n = 0
        self._poked = -1
        self.failures: list[BaseException] = []
        self._watches: list[tuple[Watched, Callable]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="zenform-watchdog", daemon=True)

    def __enter__(self) -> Watchdog:
        if self._ticker is not None:
            self._ticker.add(self)
        else:
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.remove(self)
        else:
            self._thread.join(timeout=2.0)

    def watch(self, presence: Watched, handler: Callable[[str, Any], None]) -> None:
        with self._lock:
            self._watches.append((presence, handler))

    def fail(self, exc: BaseException) -> None:
        """Report a failure from any thread; the blocked (or next) ``recv`` raises it."""
        self.failures.append(exc)

    def check(self) -> None:
        if self.failures:
            raise self.failures[0]

    def recv(self, sub: Subscriber, key: str, deadline: float, limit: int = codec.MAX_CONTROL):
        if self.failures:
            raise self.failures[0]
        decode = self.codec.decode
        while True:
            self._n += 1
            self._wait = (self._n, key, deadline)
            payload = sub.recv()
            self._wait = None
            try:
                msg = decode(payload, limit)
            except codec.Rejected as exc:
                self.codec.reject(exc.kind)
                if time.monotonic() >= deadline:   # a flood must not hide the deadline
                    self.check()
                    return None
                continue
            if msg is codec.WAKE:
                if self.failures:
                    raise self.failures[0]
                if time.monotonic() >= deadline:
                    return None
                continue  # a late wake-up meant for an earlier wait
            return msg

    def next(self, inbox: Inbox, deadline: float):
        get = inbox.get
        while True:
            if self.failures:
                raise self.failures[0]
            left = deadline - time.monotonic()
            if left <= 0:            # checked before every sample: a flood must not hide it
                return None
            inbox.check()
            if not inbox.empty():       # already there: no wait to register with the thread
                item = inbox.try_get()
                if item is not None:
                    return item
                continue
            self._n += 1
            self._wait = (self._n, inbox, deadline)
            try:
                item = get(timeout=left)
            except queue.Empty:
                item = None
            self._wait = None
            if item is not None:
                return item
            # the deadline (checked above), a failure, or a late wake-up meant for an earlier wait

    def _run(self) -> None:
        while not self._stop.wait(self._poll):
            self.poll()

    def poll(self) -> None:
        """One round of the watchdog's thread (or of a shared ``Ticker``'s): the presence
        events handled, a wait past its deadline (or failed) woken."""
        with self._lock:
            watches = list(self._watches)
        for presence, handler in watches:
            try:
                while (event := presence.try_recv()) is not None:
                    handler(*event)
            except Exception as exc:  # a closed session while shutting down
                if not self._stop.is_set():
                    self.fail(exc)
        wait = self._wait
        if wait is None or wait[0] == self._poked:
            return
        n, key, deadline = wait
        if self.failures or time.monotonic() >= deadline:
            self._poked = n
            try:
                if isinstance(key, str):
                    self._bus.wake(key, self._wake)
                else:
                    key.wake()          # an ``Inbox``
            except Exception:
                pass  # the session is closing; the main loop is leaving anyway


class Ticker:
    """One thread that runs the rounds (``Watchdog.poll``) of every ``Watchdog`` given it:
    the followers of one process share it instead of a thread each. Used as a ``with`` block."""

    def __init__(self, poll: float = 0.02):
        self._poll = poll
        self._dogs: list[Watchdog] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="zenform-watchdogs", daemon=True)

    def add(self, dog: Watchdog) -> None:
        with self._lock:
            self._dogs.append(dog)

    def remove(self, dog: Watchdog) -> None:
        with self._lock:
            if dog in self._dogs:
                self._dogs.remove(dog)

    def __enter__(self) -> Ticker:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.wait(self._poll):
            with self._lock:
                dogs = list(self._dogs)
            for dog in dogs:
                dog.poll()


def drain(sub: Subscriber, cod: codec.Codec, limit: int = codec.MAX_CONTROL):
    """Every valid message already waiting in ``sub`` (foreign traffic counted and skipped)."""
    while (payload := sub.try_recv()) is not None:
        try:
            yield cod.decode(payload, limit)
        except codec.Rejected as exc:
            cod.reject(exc.kind)


def read_batch(sub, cod: codec.Codec, batch: int, limit: int = codec.MAX_CONTROL) -> tuple[list, int]:
    """The valid messages among at most ``batch`` payloads waiting in ``sub`` (foreign ones
    counted by kind and skipped), and how many payloads were read: unlike ``drain``,
    bounded however many are rejected."""
    out: list = []
    for n in range(batch):
        if (payload := sub.try_recv()) is None:
            return out, n
        try:
            out.append(cod.decode(payload, limit))
        except codec.Rejected as exc:
            cod.reject(exc.kind)
    return out, batch


def find_stop(sub, cod):
    """A ``Stop`` already waiting in ``sub`` (foreign traffic skipped and counted), or None."""
    for msg in drain(sub, cod):
        if type(msg) is codec.Stop:
            return msg
    return None
