"""``inbound.Inbound`` holding and draining on the in-process transport (grant clock): an owed
State becomes its sender's held row, with the delivery counted; what waits early is kept
for its tick; a State owed for another tick, or none at all, is an error."""

from __future__ import annotations

import time

import numpy as np
import pytest

from zenform.runtime.errors import LockstepTimeout, TransportError
from zenform.runtime.lockstep.inbound import Inbound
from zenform.runtime.lockstep.seat import Seat
from zenform.runtime.results.traffic import AgentCounters
from zenform.runtime.transport.bus import Planes, Watchdog
from zenform.runtime.transport.memory import Hub
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys

RUN = "hold"
KEYS = Keys(RUN)
B = 6


class _Line:
    """A fault line that keeps what it is offered and holds a fixed row."""

    def __init__(self):
        self.dropped, self.offered = 0, []

    def offer(self, j, seq, sent_tick, vec) -> None:
        self.offered.append((j, seq, sent_tick, float(vec[0])))

    def held(self, k: int) -> np.ndarray:
        return np.full((2, B), float(k))


@pytest.fixture
def node():
    """Agent 0 hearing agents 1 and 2, and their State publishers."""
    cod = codec.Codec(RUN, codec.insecure_secret(RUN))
    hub = Hub()
    planes = Planes(hub.transport(), hub.transport())
    with planes, Watchdog(planes, cod) as wd:
        def make(inbox=None):
            c = AgentCounters.for_neighbours((1, 2), pid=0, host="")
            ib = Inbound(Seat(RUN, 0, cod, 10, 0.2), (1, 2), np.zeros((2, B)), inbox=inbox, counters=c)
            ib.bind(planes, KEYS, wd)
            return ib, c
        pubs = {j: hub.transport().publisher(KEYS.state(j)).put for j in (1, 2)}

        def send(j, k, seq):
            pubs[j](cod.encode(codec.State(RUN, j, k, seq, (float(10 * j + k),) * B)))
        yield make, send, cod


def test_an_owed_state_becomes_its_senders_held_row(node):
    make, send, cod = node
    ib, c = make()
    send(2, 0, 1)
    ib.take([2], 1, time.monotonic() + 5)
    assert ib.held_for(1)[1, 0] == 20.0 and ib.held_for(1)[0, 0] == 0.0
    assert ib.last_seq == {1: 0, 2: 1}
    assert c.delivered_from == {1: 0, 2: 1}
    assert c.delivered_bytes_from == {1: 0, 2: codec.state_size(RUN, 2, 0, 1, B)}
    assert cod.counts() == {}


def test_what_waits_early_is_kept_for_its_tick(node):
    make, send, cod = node
    ib, c = make()
    send(1, 0, 1)
    send(1, 1, 2)                                   # already out before tick 1 is computed
    ib.take([1], 1, time.monotonic() + 5)
    ib.drain(1)
    assert [st.tick for st in ib.pending[1]] == [1]
    ib.take([1], 2, time.monotonic() + 0.2)         # no wait: it is kept already
    assert ib.held[0, 0] == 11.0 and c.delivered_from[1] == 2


def test_a_state_kept_for_an_earlier_tick_is_an_error(node):
    make, send, _ = node
    ib, _ = make()
    send(1, 0, 1)
    ib.drain(1)                                     # read during tick 1: owed for tick 1
    assert len(ib.pending[1]) == 1
    with pytest.raises(TransportError, match="of tick 0, owed for tick 1"):
        ib.take([1], 2, time.monotonic() + 5)


def test_a_missing_state_times_out_naming_the_sender(node):
    make, _, _ = node
    ib, _ = make()
    t0 = time.monotonic()
    with pytest.raises(LockstepTimeout, match="agent 2"):
        ib.take([2], 1, time.monotonic() + 0.2)
    assert time.monotonic() - t0 < 3.0


def test_under_a_fault_schedule_the_line_decides_what_is_held(node):
    make, send, _ = node
    line = _Line()
    ib, c = make(inbox=line)
    send(1, 0, 1)
    ib.take([1], 1, time.monotonic() + 5)
    assert line.offered == [(1, 1, 0, 10.0)] and ib.held[0, 0] == 0.0
    assert ib.held_for(3)[0, 0] == 3.0 and c.delivered_from[1] == 1
