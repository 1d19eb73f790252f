"""The receive side of one agent node: the broadcasts it is owed and what it holds.

A neighbour j's message on ``agent/<j>/state`` is admitted by ``protocol.admit_state`` (the
next seq, of a tick not yet past, with the vector length of j's initial broadcast) and kept
in ``pending[j]`` until the tick it is owed for (``delivery.held_from``); then it becomes j's
held row, through the fault ``Inbox`` when there is a schedule. Under neighbour sync
``round`` first takes j's tick note of the tick before on the clock plane
(``protocol.admit_note``: did j broadcast, with which seq) and stops waiting for j once
j's scheduled crash tick is past (``protocol.waits_for``); a broadcast the fault schedule
delays is still taken off the wire in the tick after it was sent, and the ``Inbox`` keeps it
until it falls due, so the receiver never waits for it.
"""

from __future__ import annotations

from zenform.runtime import codec, protocol
from zenform.runtime.bus import drain
from zenform.runtime.delivery import held_from
from zenform.runtime.errors import LockstepTimeout, TransportError


class Inbound:
    """Follower ``me``'s view of its neighbours ``nbrs`` (held rows in that order).

    ``held``: the (K, B) initial broadcasts, updated in place; ``inbox``: a
    ``faults.Inbox`` or None; ``c``: the node's counters (deliveries are counted here);
    ``rec``: an ``AgentRecorder`` or None; ``crash``: follower -> scheduled crash tick
    (``faults.crash_ticks``).
    """

    def __init__(self, me: str, run_id: str, cod: codec.Codec, nbrs, held, lengths: dict[int, int], *,
                 inbox, counters: dict, rec, n_ticks: int, wait_timeout: float,
                 crash: dict[int, int] | None = None):
        self.me, self.run_id, self.cod, self.reject = me, run_id, cod, cod.reject
        self.nbrs, self.held, self.length = tuple(nbrs), held, lengths
        self.row = {j: r for r, j in enumerate(self.nbrs)}
        self.limit = {j: codec.max_state(b) for j, b in lengths.items()}
        self.inbox, self.c, self.rec = inbox, counters, rec
        self.n_ticks, self.wait_timeout = n_ticks, wait_timeout
        self.crash = dict(crash or {})
        self.last_seq = {j: 0 for j in self.nbrs}
        self.pending: dict[int, codec.State | None] = {j: None for j in self.nbrs}   # j's next state
        self.noted_at = {j: -1 for j in self.nbrs}                                  # j's last tick note

    def bind(self, planes, keys, wd, notes: bool = False) -> None:
        """Subscribe every neighbour's state key on the control plane and (``notes``:
        neighbour sync) its tick-note key on the clock plane; waits go through ``wd``."""
        self.keys = {j: keys.state(j) for j in self.nbrs}
        self.subs = {j: planes.control.subscriber(self.keys[j]) for j in self.nbrs}
        self.note_keys = {j: keys.note(j) for j in self.nbrs} if notes else {}
        self.note_subs = {j: planes.clock.subscriber(self.note_keys[j]) for j in self.note_keys}
        self.wd = wd

    def held_for(self, k: int):
        """The (K, B) rows the agent integrates tick k with."""
        return self.held if self.inbox is None else self.inbox.held(k)

    def offer(self, j: int, st, k: int) -> None:
        """One message from ``agent/<j>/state`` during tick k: j's next broadcast is kept."""
        kind = protocol.admit_state(st, j, last_seq=self.last_seq[j], pending=self.pending[j] is not None,
                                    k=k, n_ticks=self.n_ticks, length=self.length[j])
        if kind is None:
            self.pending[j] = st
        else:
            self.reject(kind)

    def drain_others(self, owed, k: int) -> None:
        """Read what waits on the state keys tick k does not need (foreign traffic, or a
        broadcast of the tick being computed, which is kept)."""
        for j, sub in self.subs.items():
            if j not in owed:
                for msg in drain(sub, self.cod, self.limit[j]):
                    self.offer(j, msg, k)

    def round(self, k: int, deadline: float) -> list[int]:
        """Neighbour sync: every neighbour's tick note of tick k-1 (clock plane; none from a
        neighbour crashed before tick k-1); returns those that broadcast, whose States
        ``take`` then waits for on the control plane (nothing is ordered across planes)."""
        owed = []
        for j in self.nbrs:
            if not protocol.waits_for(self.crash, j, k):
                continue
            while self.noted_at[j] != k - 1:
                msg = self.wd.recv(self.note_subs[j], self.note_keys[j], deadline)
                if msg is None:
                    raise LockstepTimeout(sender=f"agent {j}", receiver=self.me, tick=k - 1,
                                          waited=self.wait_timeout, what="tick note")
                kind = protocol.admit_note(msg, j, k=k, last_seq=self.last_seq[j])
                if kind is None:
                    self.noted_at[j] = k - 1
                    if msg.broadcast:
                        owed.append(j)
                else:
                    self.reject(kind)
        return owed

    def take(self, owed, k: int, deadline: float) -> None:
        """Hold every owed broadcast of tick k-1 (through the fault inbox, if any)."""
        c = self.c
        for j in owed:
            r = self.row.get(j)
            if r is None:
                continue
            while self.pending[j] is None:
                st = self.wd.recv(self.subs[j], self.keys[j], deadline, self.limit[j])
                if st is None:
                    raise LockstepTimeout(sender=f"agent {j}", receiver=self.me, tick=k - 1,
                                          waited=self.wait_timeout, what="state broadcast")
                self.offer(j, st, k)
            st, self.pending[j] = self.pending[j], None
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
            c["delivered_from"][j] += 1
            c["delivered_bytes_from"][j] += codec.state_size(self.run_id, j, st.tick, st.seq, len(st.values))
