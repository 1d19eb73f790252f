"""One receive queue for both planes (``bus.Inbox``, ``inbound.Inbound``): under neighbour sync
a neighbour's message of tick k-1 is its State (control plane) or its quiet note (clock
plane), in either order across the planes, and its later messages wait their turn (several
States may be kept, in seq order); floods and sealed out-of-turn copies on a quiet
neighbour's keys change nothing (the run equals ``zenform sim``)."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import assert_same_run
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.errors import LockstepTimeout
from zenform.runtime.launch.in_process import run_in_process
from zenform.runtime.launch.outcome import assemble_run
from zenform.runtime.lockstep.inbound import Inbound
from zenform.runtime.lockstep.seat import Seat
from zenform.runtime.results.traffic import AgentCounters
from zenform.runtime.transport.bus import CLOCK, CONTROL, Inbox, InboxOverflow, Planes, Watchdog
from zenform.runtime.transport.memory import Hub
from zenform.runtime.wire import codec, protocol
from zenform.runtime.wire.keys import Keys

PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"
RUN = "inbox"
B = 6


def _receiver(planes, cod, n_ticks=10, nbrs=(1,)):
    held = np.zeros((len(nbrs), B))
    c = AgentCounters.for_neighbours(nbrs, pid=0, host="")
    ib = Inbound(Seat(RUN, 0, cod, n_ticks, 0.2), nbrs, held, inbox=None, counters=c)
    return ib, held, c


class _Sender:
    """Agent j's two publishers: its States (control) and quiet notes (clock)."""

    def __init__(self, planes, cod, j=1):
        keys = Keys(RUN)
        self.cod, self.j, self.seq = cod, j, 0
        self.state = planes.control.publisher(keys.state(j))
        self.note = planes.clock.publisher(keys.note(j))

    def broadcast(self, k):
        self.seq += 1
        self.state.put(self.cod.encode(codec.State(RUN, self.j, k, self.seq, (float(k),) * B)))

    def quiet(self, k, seq=None):
        self.note.put(self.cod.encode(codec.Ack(RUN, self.j, k, False, self.seq if seq is None else seq)))


@pytest.fixture
def wire():
    cod = codec.Codec(RUN, codec.insecure_secret(RUN))
    control, clock = Hub(), Hub()
    planes = Planes(control.transport(), clock.transport())
    with planes, Watchdog(planes, cod) as wd:
        yield planes, cod, wd


def test_a_state_or_a_quiet_note_in_any_order_across_the_planes(wire):
    planes, cod, wd = wire
    ib, held, c = _receiver(planes, cod)
    ib.bind(planes, Keys(RUN), wd, notes=True)
    j = _Sender(planes, cod)
    # j: quiet at 0, broadcasts at 1, 2 and 3, quiet at 4; the States come first, the notes
    # (clock plane) after them
    for k in (1, 2, 3):
        j.broadcast(k)
    j.quiet(0, seq=0)
    j.quiet(4)
    deadline = time.monotonic() + 5
    assert ib.round(1, deadline) == []                 # tick 0: the quiet note
    for k in (2, 3, 4):
        assert ib.round(k, deadline) == [1]            # ticks 1..3: three States kept in turn
        ib.take([1], k, deadline)
        assert held[0, 0] == k - 1 and ib.last_seq[1] == k - 1
    assert ib.round(5, deadline) == []                 # tick 4: quiet, with seq 3
    assert c.delivered_from[1] == 3 and cod.counts() == {}


def test_copies_garbage_and_a_note_that_contradicts_the_states_are_refused(wire):
    planes, cod, wd = wire
    ib, held, _ = _receiver(planes, cod)
    ib.bind(planes, Keys(RUN), wd, notes=True)
    j = _Sender(planes, cod)
    keys = Keys(RUN)
    raw_c, raw_k = planes.control.publisher(keys.state(1)), planes.clock.publisher(keys.note(1))
    j.broadcast(0)
    first = cod.encode(codec.State(RUN, 1, 0, 1, (0.0,) * B))
    raw_c.put(first)                                   # a replay of the State just sent
    raw_c.put(os.urandom(40))                          # garbage on both keys
    raw_k.put(os.urandom(20))
    j.quiet(0, seq=1)                                  # a note of a tick the State stood for
    deadline = time.monotonic() + 5
    assert ib.round(1, deadline) == [1]
    ib.take([1], 1, deadline)
    ib.drain(1)
    j.quiet(1, seq=0)                                  # says a State of j is missing: refused
    with pytest.raises(LockstepTimeout, match="state broadcast or tick note"):
        ib.round(2, time.monotonic() + 0.2)
    counts = cod.counts()
    assert counts.get("replay", 0) >= 2 and counts.get("tick", 0) == 1
    assert sum(counts.values()) >= 5


def test_the_inbox_wakes_a_waiting_reader_on_a_failure(wire):
    planes, cod, wd = wire
    box = Inbox()
    threading.Timer(0.1, wd.fail, args=(RuntimeError("gone"),)).start()
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="gone"):
        wd.next(box, time.monotonic() + 10)
    assert time.monotonic() - t0 < 2


def test_an_inbox_past_its_capacity_fails_the_wait(wire):
    planes, cod, wd = wire
    box = Inbox(capacity=4)
    for i in range(5):
        box.put(i)
    with pytest.raises(InboxOverflow):
        wd.next(box, time.monotonic() + 5)
    box.get()
    assert wd.next(box, time.monotonic() + 5) == 1      # at the capacity: read in order


def _rogue(hubs, stop, cod, n):
    """Floods every agent's state and note key with garbage, and replays sealed copies of
    the genuine messages already sent (out of turn by the time they arrive)."""
    keys = Keys("inproc")
    seen = 0
    while not stop.is_set():
        for i in range(n):
            hubs[CONTROL].put(keys.state(i), os.urandom(48))
            hubs[CLOCK].put(keys.note(i), os.urandom(24))
        for plane in (CONTROL, CLOCK):
            tapped = hubs[plane].tapped
            for key, payload in tapped[seen:seen + 8] if plane == CONTROL else tapped[-4:]:
                hubs[plane].put(key, payload)
        seen += 8
        time.sleep(0.0005)


@pytest.mark.parametrize("sync", [protocol.NEIGHBOURS, protocol.COORDINATOR])
def test_a_flood_on_a_quiet_neighbours_keys_changes_nothing(sync):
    """Agent 2 of the paper's graph hears only agent 0; agent 0's keys (and every other's)
    are flooded with garbage and stale sealed copies during the whole run."""
    scenario = load_scenario(PAPER, ["time.duration=0.2"])
    ref = run_reference(scenario)
    hubs = {CONTROL: Hub(tap=True), CLOCK: Hub(tap=True)}
    cod = codec.Codec("inproc", codec.insecure_secret("inproc"))
    stop = threading.Event()
    rogue = threading.Thread(target=_rogue, args=(hubs, stop, cod, scenario.n_followers), daemon=True)
    rogue.start()
    try:
        report = run_in_process(scenario, sync=sync, hubs=hubs, threads=2, wait_timeout=20.0)
    finally:
        stop.set()
        rogue.join(5)
    run = assemble_run(scenario, report, endpoint="inproc", processes=[], wall_s=0.0)
    assert_same_run(run.sim_result(scenario), ref)
    rejected = sum(sum(r.counters["rejected"].values()) for r in report.results.values())
    assert rejected > 0
