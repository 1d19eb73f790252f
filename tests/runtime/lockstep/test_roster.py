"""``presence.Roster`` on the in-process transport: a node waits for its listeners' tokens,
a neighbour's token lost mid-run fails its wait (not a crash on schedule), and the
coordinator's token counts only once its first grant was read."""

from __future__ import annotations

import time

import pytest

from zenform.runtime.errors import CoordinatorLost, LockstepTimeout, NeighbourLost
from zenform.runtime.lockstep.presence import Roster
from zenform.runtime.transport.bus import Inbox, Planes, Watchdog
from zenform.runtime.transport.memory import Hub
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys

RUN = "roster"
KEYS = Keys(RUN)


@pytest.fixture
def world():
    """Agent 0's roster (it hears 1 and 2; 2 crashes on schedule) on two hubs, and a way to
    declare tokens as others would."""
    control, clock = Hub(), Hub()
    planes = Planes(control.transport(), clock.transport())
    cod = codec.Codec(RUN, codec.insecure_secret(RUN))
    tick = {"k": -1}
    roster = Roster(KEYS, "agent 0", (1, 2), {2: 3}, n_ticks=10, tick=lambda: tick["k"], client=True, clock=True)
    with planes, Watchdog(planes, cod) as wd:
        roster.watch(planes, wd)
        others = (control.transport(), clock.transport())
        yield roster, wd, tick, others


def _agent_up(others, j):
    control, clock = others
    return control.token(KEYS.alive_control(j)), clock.token(KEYS.alive_agent(j))


def test_the_listeners_tokens_on_both_planes_are_awaited(world):
    roster, _, _, others = world
    _agent_up(others, 1)
    others[0].token(KEYS.alive_control(2))               # agent 2: the control plane only
    with pytest.raises(LockstepTimeout, match="agent 2"):
        roster.await_listeners({1, 2}, 0.3)
    others[1].token(KEYS.alive_agent(2))
    roster.await_listeners({1, 2}, 5.0)


def test_a_neighbour_lost_mid_run_fails_the_wait_but_not_a_scheduled_crash(world):
    roster, wd, tick, others = world
    tokens = {j: _agent_up(others, j) for j in (1, 2)}
    roster.await_listeners({1, 2}, 5.0)
    tick["k"] = 4
    for t in tokens[2]:
        t.undeclare()                                    # crashes on schedule
    for t in tokens[1]:
        t.undeclare()
    with pytest.raises(NeighbourLost, match="neighbour agent 1 disappeared at tick 4"):
        wd.next(Inbox(), time.monotonic() + 5)
    assert len(wd.failures) == 1


def test_a_token_gone_before_the_start_is_forgotten(world):
    roster, wd, _, others = world
    forged = _agent_up(others, 1)
    roster.await_listeners({1}, 5.0)
    for t in forged:
        t.undeclare()
    deadline = time.monotonic() + 5
    while 1 in roster.seen and time.monotonic() < deadline:
        wd.check()                                       # (the watchdog thread reads the event)
        time.sleep(0.01)
    assert 1 not in roster.seen and wd.failures == []


def test_the_coordinators_token_counts_once_its_grant_came(world):
    roster, wd, _, others = world
    token = others[1].token(KEYS.alive_coordinator)
    token.undeclare()                                    # before any grant: a hint gone
    with pytest.raises(CoordinatorLost, match="went before its first grant"):
        roster.trust_coordinator()
    assert roster.coordinator_gone and wd.failures == []
