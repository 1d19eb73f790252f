"""Fault injection: the ``[faults]`` schedule and its seeded per-link decisions.

One place for both engines. Faults act in simulated time at the receiving end of each
directed link ``j -> i``: the receiver is offered every broadcast of j in send order (the
in-process engine hands it over; the distributed runtime receives every ``State`` on the
wire, so the lock-step protocol stays exact) and its ``Inbox`` decides, per message:

1. **outage**: the broadcast instant ``t_s = (k_s + 1) h`` lies in an outage (or partition)
   window of the link: dropped;
2. **loss**: Bernoulli with probability ``loss``, or Gilbert-Elliott: a good/bad Markov
   chain stepped once per message (``p_good_bad``, ``p_bad_good``), then a drop with
   ``loss_good`` or ``loss_bad``;
3. **delay**: ``d = delay_ticks + ceil(U tau_max / h)``, ``U`` uniform on [0, 1): the
   message, normally held from tick ``k_s + 1``, is held from tick ``k_s + 1 + d`` (the tick
   in which it falls due). Messages may overtake each other; the receiver holds the newest
   by ``seq`` and discards an older one that falls due later (``superseded``).

The random draws come from ``SeedSequence([seed, FAULT_TAG]).spawn(N * N)[j * N + i]``,
three uniforms per message whatever the options (so a link's decisions depend only on the
seed, the link and the message's seq), so both engines decide identically.

A crash ``{agent, time}`` stops follower ``agent`` before tick ``k_c = ceil(time / h)``:
it computes ticks ``0 .. k_c - 1``; its record ends at sample ``k_c`` (NaN after); its
neighbours keep holding its last delivered broadcast (``zenform run`` SIGKILLs its process).

Every injected fault is an event ``(kind, sender, receiver, seq, sent_tick, tick)`` with
``tick`` the tick it takes effect (arrival tick of a dropped message, due tick of a delayed
one, crash tick); the run directory gets them as ``faults.npz`` and ``traffic.json`` the
totals ``state_messages_dropped`` and ``state_messages_delayed``.
"""

from __future__ import annotations

import heapq
import json
import math
from pathlib import Path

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
    n = int(scenario.n_followers)
    child = np.random.SeedSequence([int(scenario.seed), FAULT_TAG]).spawn(n * n)[sender * n + receiver]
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


class Inbox:
    """What follower ``i`` holds of its neighbours, under the fault schedule and the predictor.

    ``offer(j, seq, sent_tick, vec)`` hands over j's broadcast of tick ``sent_tick`` (in
    the tick after it was sent, in seq order); ``held(k)`` returns the (K, B) rows the agent
    integrates tick k with, in neighbour order. The predictor (``x_hat``, ``x'^c``) applies
    to the paper's law only (B = 6 and a ``[controller]``); any other law holds the raw
    broadcasts.
    """

    def __init__(self, scenario, i: int, neighbours, initial: dict[int, np.ndarray]):
        self.i = int(i)
        self.nbrs = tuple(int(j) for j in neighbours)
        self.row = {j: r for r, j in enumerate(self.nbrs)}
        k = len(self.nbrs)
        b = len(next(iter(initial.values()))) if initial else 6
        self.raw = np.zeros((k, b))
        for j, r in self.row.items():
            self.raw[r] = initial[j]
        self.seq = np.zeros(k, dtype=np.int64)
        self.sent = np.full(k, INITIAL_SENT_TICK, dtype=np.int64)   # t = 0 state: held from tick 0
        self.delivered = np.zeros(k, dtype=np.int64)    # tick it became held
        self.channels = {j: LinkChannel(scenario, j, self.i) for j in self.nbrs}
        self.pending: list[tuple[int, int, int, int, np.ndarray]] = []  # (due, row, seq, sent, vec)
        self.tick = float(scenario.time.tick)
        paper = b == 6 and getattr(scenario, "controller", None) is not None
        self.mode = getattr(scenario, "predictor", "off") if paper else "off"
        self.horizon = float(getattr(scenario, "predictor_horizon", 0.0))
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
    """The fault events of a run from its trigger ticks alone (the same Inbox decisions the
    engines made live): for the in-process engine's record and as a cross-check."""
    n, n_ticks = int(scenario.n_followers), int(scenario.n_ticks)
    crash = crash_ticks(scenario)
    zero = np.zeros(1)                    # the decisions do not depend on the vector
    inboxes = [Inbox(scenario, i, scenario.neighbours(i), {j: zero for j in scenario.neighbours(i)})
               for i in range(n)]
    for box in inboxes:
        box.mode = "off"                  # no predictor needed to replay decisions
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


def summary(events: np.ndarray, scenario) -> dict:
    """Totals for ``traffic.json``."""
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


def write_record(path: str | Path, scenario, events: np.ndarray | None = None, *,
                 trigger_ticks=None, extra: dict | None = None) -> dict:
    """Write ``faults.npz`` into the run directory and merge the totals into ``traffic.json``.

    ``events``: the engine's live log; without it the events are replayed from
    ``trigger_ticks`` (or from the directory's ``timeseries.npz``). Returns the totals.
    """
    from zenform.runtime.results.rundir import atomic_write_bytes, atomic_write_json

    path = Path(path)
    if events is None:
        if trigger_ticks is None:
            with np.load(path / "timeseries.npz") as data:
                agents, ticks = data["trigger_agent"], data["trigger_tick"]
            trigger_ticks = [ticks[agents == i] for i in range(scenario.n_followers)]
        events = replay(scenario, trigger_ticks)
    events = event_array(events)
    import io

    bio = io.BytesIO()
    np.savez_compressed(bio, **{name: events[:, c] for c, name in enumerate(EVENT_FIELDS)},
                        kind_names=np.array([KINDS[k] for k in sorted(KINDS)]),
                        kind_codes=np.array(sorted(KINDS), dtype=np.int64))
    atomic_write_bytes(path / "faults.npz", bio.getvalue())
    totals = summary(events, scenario) | dict(extra or {})
    tpath = path / "traffic.json"
    traffic = json.loads(tpath.read_text()) if tpath.exists() else {}
    traffic.update(totals)
    atomic_write_json(tpath, traffic)
    return totals


def load_record(path: str | Path) -> np.ndarray:
    """``faults.npz`` back as the (M, 6) event array."""
    with np.load(Path(path) / "faults.npz") as data:
        return np.stack([data[name] for name in EVENT_FIELDS], axis=1) if len(data["kind"]) else \
            np.zeros((0, 6), dtype=np.int64)
