"""Fault injection: the ``[faults]`` schedule and its seeded per-link decisions, for every engine.

Faults act at the receiving end of each directed link j -> i, in simulated time. The
receiver is offered every broadcast of j in send order, and the fault buffer decides for
each one: drop it (outage or loss), hold it back (delay), or hold it (with the predictor).
Each link draws from its own seeded stream, so both engines decide alike. Every decision
and every crash is an event (``EVENT_FIELDS``). The rules: docs/scenarios.md, "Faults".
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from zenform.agents.predictor import predict_held
from zenform.runtime.network.delivery import INITIAL_SENT_TICK, held_from

#: the SeedSequence tag of the fault streams (the disturbance streams use the bare seed)
FAULT_TAG = 0xFA17
KINDS = {1: "loss", 2: "outage", 3: "delay", 4: "superseded", 5: "undelivered", 6: "crash"}
LOSS, OUTAGE, DELAY, SUPERSEDED, UNDELIVERED, CRASH = 1, 2, 3, 4, 5, 6
DROPS = (LOSS, OUTAGE)
EVENT_FIELDS = ("kind", "sender", "receiver", "seq", "sent_tick", "tick")
_CHUNK = 256


def crash_ticks(scenario) -> dict[int, int]:
    """Follower -> the first tick it does not compute (``ceil(time / h)``)."""
    tick, n_ticks = float(scenario.time.tick), int(scenario.n_ticks)
    out = {int(a): max(0, math.ceil(t / tick - 1e-9)) for a, t in scenario.faults.crash}
    return {a: k for a, k in out.items() if k < n_ticks}


def alive(crash: dict[int, int], i: int, k: int) -> bool:
    """Whether follower i computes tick k."""
    return k < crash.get(i, k + 1)


def receives(crash: dict[int, int], i: int, k: int) -> bool:
    """Whether follower i is offered the broadcasts made at the end of tick k (it would hold
    them from tick k + 1; the last tick's broadcasts are offered too, as the distributed
    runtime's final grant drains them)."""
    due = held_from(k)
    return due < crash.get(i, due + 1)


def link_rng(scenario, sender: int, receiver: int) -> np.random.Generator:
    """The link's stream: child ``sender * n + receiver`` of ``SeedSequence([seed, FAULT_TAG]).spawn(n * n)``,
    built alone (its ``spawn_key``)."""
    n = int(scenario.n_followers)
    child = np.random.SeedSequence([int(scenario.seed), FAULT_TAG], spawn_key=(int(sender) * n + int(receiver),))
    return np.random.default_rng(child)


class LinkChannel:
    """The decisions of one directed link, message by message in seq order."""

    def __init__(self, scenario, sender: int, receiver: int):
        self.sender, self.receiver = sender, receiver
        self.spec = scenario.faults.link(sender, receiver)
        self.tick = float(scenario.time.tick)
        self.outages = [(o.start, o.end) for o in scenario.faults.outages
                        if o.sender == sender and o.receiver == receiver]
        self.rng = link_rng(scenario, sender, receiver)
        self._u = np.empty((0, 3))
        self._next = 0
        self.bad = False          # Gilbert-Elliott state (starts good)
        self.seq = 0

    def _draw(self) -> np.ndarray:
        if self._next >= len(self._u):
            self._u = self.rng.random((_CHUNK, 3))
            self._next = 0
        u = self._u[self._next]
        self._next += 1
        return u

    def decide(self, seq: int, sent_tick: int) -> tuple[int, int]:
        """(kind, delay_ticks): kind 0 delivered (maybe late), LOSS or OUTAGE dropped."""
        if seq != self.seq + 1:
            raise ValueError(f"link {self.sender}->{self.receiver}: message seq {seq} after {self.seq}")
        self.seq = seq
        u = self._draw()
        s = self.spec
        if s.burst is not None:
            b = s.burst
            self.bad = (u[0] >= b.p_bad_good) if self.bad else (u[0] < b.p_good_bad)
            p = b.loss_bad if self.bad else b.loss_good
        else:
            p = s.loss
        t_sent = (sent_tick + 1) * self.tick
        if any(start <= t_sent < end for start, end in self.outages):
            return OUTAGE, 0
        if u[1] < p:
            return LOSS, 0
        d = s.delay_ticks
        if s.tau_max > 0:
            d += math.ceil(u[2] * s.tau_max / self.tick)
        return 0, d


class DelayLine:
    """What follower ``i`` holds of its neighbours, under the fault schedule and the predictor:
    each message dropped, held back until it falls due, or held.

    ``held``: the (K, B) broadcasts held at t = 0, in neighbour order (copied).
    ``offer(j, seq, sent_tick, vec)`` hands over j's broadcast of tick ``sent_tick`` (in
    the tick after it was sent, in seq order); ``held(k)`` returns the (K, B) rows the agent
    integrates tick k with, in neighbour order. ``predictor``: the law supports the
    predictor (``LawInfo.supports_predictor``, the paper's law): the rows are then
    ``x_hat, x'^c`` under ``scenario.predictor``; otherwise the raw broadcasts.
    """

    def __init__(self, scenario, i: int, neighbours, held: np.ndarray, *, predictor: bool = False):
        self.i = int(i)
        self.nbrs = tuple(int(j) for j in neighbours)
        self.row = {j: r for r, j in enumerate(self.nbrs)}
        k = len(self.nbrs)
        self.raw = np.array(held, dtype=np.float64)
        b = self.raw.shape[1]
        self.seq = np.zeros(k, dtype=np.int64)
        self.sent = np.full(k, INITIAL_SENT_TICK, dtype=np.int64)   # t = 0 state: held from tick 0
        self.delivered = np.zeros(k, dtype=np.int64)    # tick it became held
        self.channels = {j: LinkChannel(scenario, j, self.i) for j in self.nbrs}
        self.pending: list[tuple[int, int, int, int, np.ndarray]] = []  # (due, row, seq, sent, vec)
        self.tick = float(scenario.time.tick)
        self.mode = scenario.predictor if predictor else "off"
        self.horizon = float(scenario.predictor_horizon)
        self.events: list[tuple[int, int, int, int, int, int]] = []
        self.dropped = 0
        self.delayed = 0
        self._out = np.zeros((k, b))

    def offer(self, j: int, seq: int, sent_tick: int, vec) -> None:
        r = self.row[j]
        kind, d = self.channels[j].decide(seq, sent_tick)
        arrival = held_from(sent_tick)
        if kind:
            self.events.append((kind, j, self.i, seq, sent_tick, arrival))
            self.dropped += 1
            return
        if d > 0:
            self.events.append((DELAY, j, self.i, seq, sent_tick, arrival + d))
            self.delayed += 1
            heapq.heappush(self.pending, (arrival + d, r, seq, sent_tick, np.array(vec, dtype=float)))
            return
        if self.pending:                 # keep it in due order with the delayed ones
            heapq.heappush(self.pending, (arrival, r, seq, sent_tick, np.array(vec, dtype=float)))
            return
        self._hold(r, seq, sent_tick, arrival, vec)

    def _hold(self, r, seq, sent_tick, k, vec) -> None:
        if seq < self.seq[r]:            # overtaken by a newer broadcast: keep the newest
            self.events.append((SUPERSEDED, self.nbrs[r], self.i, seq, sent_tick, k))
            return
        self.raw[r, :] = vec
        self.seq[r] = seq
        self.sent[r] = sent_tick
        self.delivered[r] = k

    def held(self, k: int) -> np.ndarray:
        while self.pending and self.pending[0][0] <= k:
            due, r, seq, sent_tick, vec = heapq.heappop(self.pending)
            self._hold(r, seq, sent_tick, due, vec)
        if self.mode == "off":
            return self.raw
        out = self._out
        for r in range(len(self.nbrs)):
            ref = k if self.mode == "age" else self.delivered[r]
            # age = t - t_sent, t_sent = (k_s + 1) h: the function the model-based trigger shares
            out[r, :3] = predict_held(self.raw[r, :3], self.raw[r, 3:], int(ref), int(self.sent[r]),
                                      self.tick, self.horizon)
            out[r, 3:] = self.raw[r, 3:]
        return out

    def finish(self) -> None:
        """At the end of the run: what is still pending was never delivered."""
        for due, r, seq, sent_tick, _ in sorted(self.pending):
            self.events.append((UNDELIVERED, self.nbrs[r], self.i, seq, sent_tick, due))
        self.pending = []

    def flat_events(self) -> list[int]:
        return [int(v) for e in self.events for v in e]


def crash_events(scenario) -> list[tuple[int, ...]]:
    return [(CRASH, a, a, 0, -1, k) for a, k in sorted(crash_ticks(scenario).items())]


def event_array(events) -> np.ndarray:
    """(M, 6) int64, rows sorted by (tick, kind, sender, receiver, seq)."""
    arr = np.asarray(list(events), dtype=np.int64).reshape(-1, 6)
    if len(arr):
        arr = arr[np.lexsort((arr[:, 3], arr[:, 2], arr[:, 1], arr[:, 0], arr[:, 5]))]
    return arr


def replay(scenario, trigger_ticks) -> np.ndarray:
    """The fault events of a run from its trigger ticks alone (the same DelayLine decisions
    the engines made live): for the reference engine's record and as a cross-check."""
    n, n_ticks = int(scenario.n_followers), int(scenario.n_ticks)
    crash = crash_ticks(scenario)
    zero = np.zeros(1)                    # the decisions depend neither on the vector nor the predictor
    inboxes = [DelayLine(scenario, i, scenario.neighbours(i), np.zeros((len(scenario.neighbours(i)), 1)))
               for i in range(n)]
    listeners = [[i for i in range(n) if j in inboxes[i].row] for j in range(n)]
    by_tick: dict[int, list[int]] = {}
    for j, ticks in enumerate(trigger_ticks):
        for k in np.asarray(ticks, dtype=np.int64).tolist():
            by_tick.setdefault(int(k), []).append(j)
    seq = [0] * n
    for k in sorted(by_tick):
        for j in sorted(by_tick[k]):
            seq[j] += 1
            for i in listeners[j]:
                if receives(crash, i, k):
                    inboxes[i].offer(j, seq[j], k, zero)
    events = crash_events(scenario)
    for i, box in enumerate(inboxes):
        last = min(crash.get(i, n_ticks), n_ticks) - 1
        box.held(last)
        box.finish()
        events.extend(box.events)
    return event_array(events)


def summary(events, scenario) -> dict:
    """The fault totals for ``traffic.json`` of a run's events (``event_array`` order)."""
    events = event_array(events)
    kinds = events[:, 0] if len(events) else np.zeros(0, dtype=np.int64)
    per_link: dict[str, dict] = {}
    for kind, j, i, *_ in events.tolist():
        if kind in (LOSS, OUTAGE, DELAY, SUPERSEDED, UNDELIVERED):
            d = per_link.setdefault(f"{j}->{i}", {name: 0 for name in
                                                   ("loss", "outage", "delay", "superseded", "undelivered")})
            d[KINDS[kind]] += 1
    crash = crash_ticks(scenario)
    return {
        "state_messages_dropped": int(np.isin(kinds, DROPS).sum()),
        "state_messages_lost": int((kinds == LOSS).sum()),
        "state_messages_outage": int((kinds == OUTAGE).sum()),
        "state_messages_delayed": int((kinds == DELAY).sum()),
        "state_messages_superseded": int((kinds == SUPERSEDED).sum()),
        "state_messages_undelivered": int((kinds == UNDELIVERED).sum()),
        "crashed": [{"agent": a, "tick": k, "time": k * float(scenario.time.tick)}
                    for a, k in sorted(crash.items())],
        "faults_per_link": per_link,
    }


def record_arrays(events) -> dict[str, np.ndarray]:
    """What ``faults.npz`` holds: one int64 column per ``EVENT_FIELDS`` name (rows in
    ``event_array`` order) and the kind codes with their names."""
    events = event_array(events)
    return {**{name: events[:, c] for c, name in enumerate(EVENT_FIELDS)},
            "kind_names": np.array([KINDS[k] for k in sorted(KINDS)]),
            "kind_codes": np.array(sorted(KINDS), dtype=np.int64)}


def events_of(arrays) -> np.ndarray:
    """``record_arrays`` (as read back from ``faults.npz``) as the (M, 6) event array."""
    if not len(arrays["kind"]):
        return np.zeros((0, 6), dtype=np.int64)
    return np.stack([arrays[name] for name in EVENT_FIELDS], axis=1)
