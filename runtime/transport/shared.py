"""A process's sessions shared by its followers: non-closing views with one presence
subscriber per key expression for the whole process.

``shared_planes(planes)`` gives every follower of a process (scale mode) the same view of
the process's ``bus.Planes``: entering and leaving it leave the sessions open (their owner
closes them), and ``presence(key)`` hands each caller its own channel (``PresenceView``) of
one liveliness subscriber per key expression (``Fanout``): the process asks the network for
the tokens' history once per key instead of once per follower, and reads each event once.
A view declared later first gets the tokens present so far, as a subscriber with history
would.
"""

from __future__ import annotations

import threading
from collections import deque

from zenform.runtime.transport.bus import Borrowed, Planes, Presence, Transport


class Fanout:
    """One presence subscriber (``source``), its events copied to every ``PresenceView``."""

    def __init__(self, source: Presence):
        self._src = source
        self._lock = threading.Lock()
        self._views: list[PresenceView] = []
        self._alive: dict[str, bool] = {}

    def view(self) -> PresenceView:
        """A new channel: the tokens present now, then every later event."""
        with self._lock:
            self._pump()
            v = PresenceView(self, deque((key, True) for key, alive in self._alive.items() if alive))
            self._views.append(v)
        return v

    def pump(self) -> None:
        with self._lock:
            self._pump()

    def _pump(self) -> None:
        while (event := self._src.try_recv()) is not None:
            self._alive[event[0]] = event[1]
            for v in self._views:
                v.events.append(event)

    def drop(self, view: PresenceView) -> None:
        with self._lock:
            if view in self._views:
                self._views.remove(view)


class PresenceView:
    """One follower's channel of a ``Fanout`` (``bus.Presence``)."""

    def __init__(self, fan: Fanout, events: deque):
        self.fan, self.events = fan, events

    def try_recv(self) -> tuple[str, bool] | None:
        if not self.events:
            self.fan.pump()
        return self.events.popleft() if self.events else None

    def undeclare(self) -> None:
        self.fan.drop(self)


class SharedTransport(Borrowed):
    """A non-closing view of ``transport`` whose ``presence`` is shared (``Fanout``)."""

    def __init__(self, transport: Transport):
        super().__init__(transport)
        self._fans: dict[str, Fanout] = {}
        self._lock = threading.Lock()
        self.presence = self._presence

    def _presence(self, key: str) -> PresenceView:
        with self._lock:
            fan = self._fans.get(key)
            if fan is None:
                fan = self._fans[key] = Fanout(self._t.presence(key))
        return fan.view()


def shared_planes(planes: Planes) -> Planes:
    """``planes`` as the one view every follower of the process gets (one plane or two)."""
    control = SharedTransport(planes.control)
    return Planes(control, SharedTransport(planes.clock) if planes.split else control)
