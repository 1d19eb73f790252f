"""The receive side of one agent node: the broadcasts it is owed and what it holds.

Each neighbour's state key, and under neighbour sync its tick-note key, feeds one
``bus.Inbox``. ``Inbound`` admits each message (``protocol.admit_state``, ``admit_quiet``)
and keeps the early ones in order. Each owed State becomes the neighbour's held row from the
tick it is owed for (``delivery.held_from``); under a fault schedule it passes through the
fault buffer first. ``drain`` reads what already waits, every tick. The queue holds what
``feeds.Feeds`` hands it: each sample decoded once per process, by its first reader. docs/runtime.md,
"Inside an agent node".
"""

from __future__ import annotations

from collections import deque

import numpy as np

from zenform.runtime.errors import LockstepTimeout, TransportError
from zenform.runtime.lockstep.feeds import Feeds, key_of, opened
from zenform.runtime.lockstep.seat import Recorder, Seat
from zenform.runtime.network.delivery import held_from
from zenform.runtime.results.traffic import AgentCounters
from zenform.runtime.transport.bus import Inbox
from zenform.runtime.wire import codec, protocol


class Inbound:
    """The follower of ``seat``'s view of its neighbours ``nbrs`` (held rows in that order).

    ``held``: the (K, B) initial broadcasts, updated in place (B: every neighbour's
    broadcast length); ``inbox``: the fault schedule's ``faults.DelayLine`` or None;
    ``counters``: the node's counters (deliveries are counted here); ``rec``: an
    ``AgentRecorder`` or None; ``crash``: follower -> scheduled crash tick
    (``faults.crash_ticks``).
    """

    def __init__(self, seat: Seat, nbrs, held: np.ndarray, *, inbox, counters: AgentCounters,
                 rec: Recorder | None = None, crash: dict[int, int] | None = None):
        self.me, self.run_id, self.cod, self.reject = seat.me, seat.run_id, seat.codec, seat.codec.reject
        self.nbrs, self.held = tuple(nbrs), held
        self.length = {j: int(held.shape[1]) for j in self.nbrs}
        self.row = {j: r for r, j in enumerate(self.nbrs)}
        self.limit = {j: codec.max_state(b) for j, b in self.length.items()}
        self.inbox, self.c, self.rec = inbox, counters, rec
        self.n_ticks, self.wait_timeout = seat.n_ticks, seat.wait
        self.crash = dict(crash or {})
        self.last_seq = {j: 0 for j in self.nbrs}
        self.pending: dict[int, deque] = {j: deque() for j in self.nbrs}   # j's next states
        self.quiet: dict[int, deque] = {j: deque() for j in self.nbrs}     # j's quiet notes (tick, seq)
        self.quiet_at = {j: -1 for j in self.nbrs}                          # j's last quiet note

    def bind(self, planes, keys, wd, notes: bool = False, feeds: Feeds | None = None) -> None:
        """Feed every neighbour's state key (control plane) and (``notes``: neighbour sync)
        its tick-note key (clock plane) into one ``bus.Inbox``, through ``feeds`` (the
        process's, shared with its mates; None: its own); waits go through ``wd``."""
        feeds = feeds or Feeds(shared=False)
        self.queue = Inbox()
        self.tag = {}                       # key -> (j, whether it is j's tick-note key, size limit)
        for j in self.nbrs:
            self.tag[keys.state(j)] = (j, False, self.limit[j])
            feeds.feed(planes.control, keys.state(j), self.queue.put)
            if notes:
                self.tag[keys.note(j)] = (j, True, codec.MAX_CONTROL)
                feeds.feed(planes.clock, keys.note(j), self.queue.put)
        self.wd = wd

    def held_for(self, k: int):
        """The (K, B) rows the agent integrates tick k with."""
        return self.held if self.inbox is None else self.inbox.held(k)

    # --- reading ----------------------------------------------------------------------------

    def _keep(self, item, k: int) -> None:
        """One item of the queue (``feeds``: a sample on a key, decoded once for all its
        listeners), read during tick k: kept if admitted."""
        j, note, limit = self.tag[key_of(item)]
        msg = opened(item, self.cod.decode, limit)
        if type(msg) is codec.Rejected:
            self.reject(msg.kind)
        elif note:
            self._note(j, msg, k)
        else:
            self.offer(j, msg, k)

    def offer(self, j: int, st, k: int) -> None:
        """One message from ``agent/<j>/state`` during tick k: kept as j's next broadcast."""
        kind = protocol.admit_state(st, j, last_seq=self.last_seq[j], pending=len(self.pending[j]),
                                    k=k, n_ticks=self.n_ticks, length=self.length[j])
        if kind is None:
            self.pending[j].append(st)
        else:
            self.reject(kind)

    def _note(self, j: int, msg, k: int) -> None:
        kind = protocol.admit_quiet(msg, j, k=k, after=self.quiet_at[j], last_seq=self.last_seq[j],
                                    n_ticks=self.n_ticks)
        if kind is None:
            self.quiet_at[j] = msg.tick
            self.quiet[j].append((msg.tick, msg.seq))
        else:
            self.reject(kind)

    def _pump(self, k: int, deadline: float) -> bool:
        """Wait for one message and keep it (False: the deadline passed)."""
        item = self.wd.next(self.queue, deadline)
        if item is None:
            return False
        self._keep(item, k)
        return True

    def drain(self, k: int) -> None:
        """Keep whatever already waits in the queue (during tick k)."""
        q = self.queue
        q.check(self.me)
        while not q.empty():
            sample = q.try_get()
            if sample is not None:            # (None: a watchdog's wake-up, nothing to keep)
                self._keep(sample, k)

    # --- neighbour sync -----------------------------------------------------------------------

    def _broadcast_at(self, j: int, k: int) -> bool | None:
        """Whether j broadcast at the end of tick k-1 (its State kept: True; its quiet note
        in: False), or None while neither is in."""
        p = self.pending[j]
        if p and p[0].tick == k - 1:
            return True
        q = self.quiet[j]
        while q and q[0][0] < k - 1:        # a note of a tick j's State already stood for
            q.popleft()
            self.reject("replay")
        if q and q[0][0] == k - 1:
            _, seq = q.popleft()
            if seq == self.last_seq[j]:
                return False
            self.reject("tick")             # its seq says a State of j is missing
        return None

    def round(self, k: int, deadline: float) -> list[int]:
        """Neighbour sync: every neighbour's message of tick k-1 (none from a neighbour
        crashed before tick k-1); returns those that broadcast (their States kept)."""
        owed = []
        for j in self.nbrs:
            if not protocol.waits_for(self.crash, j, k):
                continue
            while (sent := self._broadcast_at(j, k)) is None:
                if not self._pump(k, deadline):
                    raise LockstepTimeout(sender=f"agent {j}", receiver=self.me, tick=k - 1,
                                          waited=self.wait_timeout, what="state broadcast or tick note")
            if sent:
                owed.append(j)
        return owed

    # --- holding --------------------------------------------------------------------------------

    def take(self, owed, k: int, deadline: float) -> None:
        """Hold every owed broadcast of tick k-1 (through the fault inbox, if any)."""
        for j in owed:
            r = self.row.get(j)
            if r is None:
                continue
            while not self.pending[j]:
                if not self._pump(k, deadline):
                    raise LockstepTimeout(sender=f"agent {j}", receiver=self.me, tick=k - 1,
                                          waited=self.wait_timeout, what="state broadcast")
            st = self.pending[j].popleft()
            if held_from(st.tick) != k:
                raise TransportError(f"{self.me}: agent {j}'s broadcast seq {st.seq} is of tick {st.tick}, "
                                     f"owed for tick {k - 1}")
            self.last_seq[j] = st.seq
            dropped = False
            if self.inbox is not None:       # the fault decision, at the receiving end
                before = self.inbox.dropped
                self.inbox.offer(j, st.seq, st.tick, st.vector())
                dropped = self.inbox.dropped > before
            else:
                self.held[r] = st.values
            if self.rec is not None:
                self.rec.received(j, st.tick, st.values[:3], dropped)
            self.c.delivered(j, codec.state_size(self.run_id, j, st.tick, st.seq, len(st.values)))
