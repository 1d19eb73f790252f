"""The receive side of one agent node: the broadcasts it is owed and what it holds.

A neighbour j's message on ``agent/<j>/state`` is admitted by ``protocol.admit_state`` (the
next seq, of a tick not yet past, with the vector length of j's initial broadcast) and kept
in ``pending[j]`` until the tick it is owed for (``delivery.held_from``); then it becomes j's
held row, through the fault ``Inbox`` when there is a schedule. Under neighbour sync
``round`` also takes j's quiet notes (``protocol.admit_quiet``).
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
    ``rec``: an ``AgentRecorder`` or None.
    """

    def __init__(self, me: str, run_id: str, cod: codec.Codec, nbrs, held, lengths: dict[int, int], *,
                 inbox, counters: dict, rec, n_ticks: int, wait_timeout: float):
        self.me, self.run_id, self.cod, self.reject = me, run_id, cod, cod.reject
        self.nbrs, self.held, self.length = tuple(nbrs), held, lengths
        self.row = {j: r for r, j in enumerate(self.nbrs)}
        self.limit = {j: codec.max_state(b) for j, b in lengths.items()}
        self.inbox, self.c, self.rec = inbox, counters, rec
        self.n_ticks, self.wait_timeout = n_ticks, wait_timeout
        self.last_seq = {j: 0 for j in self.nbrs}
        self.pending: dict[int, codec.State | None] = {j: None for j in self.nbrs}   # j's next state
        self.quiet_at = {j: -1 for j in self.nbrs}                                  # j's last quiet note

    def bind(self, bus, keys, wd) -> None:
        """Subscribe every neighbour's state key on ``bus``; waits go through ``wd``."""
        self.keys = {j: keys.state(j) for j in self.nbrs}
        self.subs = {j: bus.subscriber(self.keys[j]) for j in self.nbrs}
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
        """Neighbour sync: every neighbour's message of tick k-1, its State (kept) or its
        quiet note; returns those that broadcast."""
        owed = []
        for j in self.nbrs:
            while self.pending[j] is None and self.quiet_at[j] != k - 1:
                msg = self.wd.recv(self.subs[j], self.keys[j], deadline, self.limit[j])
                if msg is None:
                    raise LockstepTimeout(sender=f"agent {j}", receiver=self.me, tick=k - 1,
                                          waited=self.wait_timeout, what="state broadcast or quiet note")
                if type(msg) is codec.Ack:
                    kind = protocol.admit_quiet(msg, j, k=k, last_seq=self.last_seq[j])
                    if kind is None:
                        self.quiet_at[j] = k - 1
                    else:
                        self.reject(kind)
                else:
                    self.offer(j, msg, k)
            if self.pending[j] is not None:
                owed.append(j)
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
