"""The two clocks (``clocks.GrantClock``, ``clocks.NeighbourClock``) on the in-process
transport, with fake agents that answer grants: what each clock grants, what it collects,
what it rejects and when it hands a crash to the run, without a coordinator."""

from __future__ import annotations

import threading
import time

import pytest

from zenform.runtime.errors import AgentFailed, LockstepTimeout
from zenform.runtime.lockstep.clocks import ClockWire, Duties, GrantClock, NeighbourClock, Schedule
from zenform.runtime.lockstep.options import Timeouts
from zenform.runtime.results.traffic import CoordinatorCounters
from zenform.runtime.transport.bus import Inbox, Watchdog
from zenform.runtime.transport.memory import Hub
from zenform.runtime.wire import codec, protocol
from zenform.runtime.wire.keys import Keys

RUN = "clocks"
KEYS = Keys(RUN)
#: a fake agent's bound on any one wait: the test fails rather than hangs
AGENT_WAIT = 10.0


def _cod() -> codec.Codec:
    return codec.Codec(RUN, codec.insecure_secret(RUN))


class FakeAgent(threading.Thread):
    """Agent ``i``: acknowledges every ``Grant(k)`` below ``n_ticks`` (broadcasting at the
    ticks in ``broadcasts``) until the last grant, or until its crash tick ``crash_at``."""

    def __init__(self, hub: Hub, i: int, n_ticks: int, broadcasts=(), crash_at: int | None = None):
        super().__init__(daemon=True, name=f"fake-agent-{i}")
        self.i, self.n_ticks, self.broadcasts, self.crash_at = i, n_ticks, set(broadcasts), crash_at
        self.cod, self.seq, self.grants = _cod(), 0, []
        bus = hub.transport()
        self.inbox = Inbox()
        bus.feed(KEYS.grant, self.inbox.put)
        self.ack = bus.publisher(KEYS.ack(i)).put

    def run(self) -> None:
        while True:
            msg = self.cod.decode(self.inbox.get(timeout=AGENT_WAIT).payload.to_bytes())
            self.grants.append((msg.tick, msg.broadcasters))
            k = msg.tick
            if k >= self.n_ticks or (self.crash_at is not None and k >= self.crash_at):
                return
            sent = k in self.broadcasts
            self.seq += sent
            self.ack(self.cod.encode(codec.Ack(RUN, self.i, k, sent, self.seq)))


class Clocked:
    """A clock's surroundings: the wire on a hub, the counters, and the duties a test sees."""

    def __init__(self, hub: Hub, n: int, n_ticks: int, *, crash_at=None, wait: float = 5.0):
        self.cod = _cod()
        bus = hub.transport()
        self.acks = bus.subscriber(KEYS.all_acks)
        self.wd = Watchdog(bus, self.cod).__enter__()
        self.wire = ClockWire(RUN, self.cod, bus.publisher(KEYS.grant),
                              lambda deadline: self.wd.recv(self.acks, KEYS.ack(0), deadline))
        self.schedule = Schedule(n, n_ticks, Timeouts(startup=wait, wait=wait), crash_at or {}, 6)
        self.counters = CoordinatorCounters(sync=protocol.COORDINATOR)
        self.dead: set[int] = set()
        self.crashes: list[tuple[list[int], int]] = []
        self.progress: list[int] = []
        self.duties = Duties(self.crash, lambda: None, self.progress.append, self.dead)
        hub.envs.append(self)

    def crash(self, agents, k: int) -> None:
        self.crashes.append((list(agents), k))
        self.dead.update(agents)

    def close(self) -> None:
        self.wd.__exit__(None, None, None)


@pytest.fixture
def hub():
    hub = Hub(tap=True)
    hub.envs = []
    yield hub
    for env in hub.envs:          # (a failed test's watchdog too)
        env.close()


def _grants(hub: Hub) -> list[tuple[int, tuple[int, ...]]]:
    cod = _cod()
    return [(m.tick, m.broadcasters) for m in (cod.decode(p) for key, p in hub.tapped if key == KEYS.grant)]


def test_the_grant_clock_grants_every_tick_with_the_broadcasters_before_it(hub):
    env = Clocked(hub, 3, 5)
    agents = [FakeAgent(hub, 0, 5), FakeAgent(hub, 1, 5, broadcasts=(0, 2)), FakeAgent(hub, 2, 5, broadcasts=(2,))]
    for a in agents:
        a.start()
    clock = GrantClock(env.schedule, env.wire, env.duties, env.counters)
    assert clock.tick is None
    clock.run()
    clock.finish()
    for a in agents:
        a.join(AGENT_WAIT)
    env.close()
    want = [(0, ()), (1, (1,)), (2, ()), (3, (1, 2)), (4, ()), (5, ())]
    assert _grants(hub) == want and agents[2].grants == want
    c = env.counters
    assert clock.tick == 5 and c.grants_sent == 6 and c.acks_received == 15
    assert c.state_messages == 3
    assert c.state_bytes == sum(codec.state_size(RUN, a, k, s, 6) for a, k, s in [(1, 0, 1), (1, 2, 2), (2, 2, 1)])
    assert env.progress == [1] and env.crashes == [] and env.cod.counts() == {}


def test_the_last_broadcasters_are_each_clocks_own(hub):
    """``final`` (B' of the last tick) is instance state: one clock's does not leak into
    another's ``Grant(n_ticks)``."""
    assert "final" not in vars(GrantClock)
    env = Clocked(hub, 1, 1)
    agent = FakeAgent(hub, 0, 1, broadcasts=(0,))
    agent.start()
    first = GrantClock(env.schedule, env.wire, env.duties, env.counters)
    first.run()
    other = GrantClock(env.schedule, env.wire, env.duties, env.counters)
    assert first.final == [0] and other.final == []
    first.finish()
    agent.join(AGENT_WAIT)
    env.close()
    assert _grants(hub)[-1] == (1, (0,))


def test_foreign_and_out_of_turn_acks_are_counted_and_skipped(hub):
    env = Clocked(hub, 2, 3)
    put = hub.transport().publisher(KEYS.ack(0)).put
    cod = _cod()
    put(cod.encode(codec.Ack(RUN, 7, 0, False, 0)))        # no agent 7
    put(cod.encode(codec.Ack(RUN, 0, 2, False, 0)))        # a tick not granted yet
    put(cod.encode(codec.Ack(RUN, 0, 0, True, 1)))
    put(cod.encode(codec.Ack(RUN, 0, 0, True, 1)))         # the same ack again
    put(cod.encode(codec.Grant(RUN, 0, ())))               # not an ack
    put(b"\x00" * 40)
    put(cod.encode(codec.Ack(RUN, 1, 0, False, 0)))
    clock = GrantClock(env.schedule, env.wire, env.duties, env.counters)
    assert clock.collect(0, []) == [0]
    env.close()
    assert env.cod.counts() == {"garbage": 1, "replay": 1, "sender": 1, "tick": 1, "unexpected": 1}
    assert env.counters.acks_received == 2 and env.counters.state_messages == 1


def test_a_missing_ack_times_out_naming_the_agent(hub):
    env = Clocked(hub, 2, 3, wait=0.2)
    agent = FakeAgent(hub, 0, 3)                            # agent 1 never answers
    agent.start()
    clock = GrantClock(env.schedule, env.wire, env.duties, env.counters)
    t0 = time.monotonic()
    with pytest.raises(LockstepTimeout, match="agent 1") as info:
        clock.run()
    assert info.value.tick == 0 and time.monotonic() - t0 < 3.0
    clock.grant(3, ())                                      # lets agent 0 go
    agent.join(AGENT_WAIT)
    env.close()


def test_an_agents_fault_ends_the_clock(hub):
    env = Clocked(hub, 1, 3)
    hub.transport().publisher(KEYS.ack(0)).put(_cod().encode(codec.Fault(RUN, 0, 0, "its own timeout")))
    clock = GrantClock(env.schedule, env.wire, env.duties, env.counters)
    with pytest.raises(AgentFailed, match="its own timeout"):
        clock.run()
    env.close()


def test_a_crash_is_handed_to_the_run_and_not_waited_for_after(hub):
    env = Clocked(hub, 2, 4, crash_at={1: 2})
    agents = [FakeAgent(hub, 0, 4), FakeAgent(hub, 1, 4, crash_at=2)]
    for a in agents:
        a.start()
    clock = GrantClock(env.schedule, env.wire, env.duties, env.counters)
    clock.run()
    clock.finish()
    for a in agents:
        a.join(AGENT_WAIT)
    env.close()
    assert env.crashes == [([1], 2)]
    assert env.counters.acks_received == 2 + 2 + 1 + 1      # agent 1 acks ticks 0 and 1 only
    assert [k for k, _ in agents[1].grants] == [0, 1, 2]


class ProgressAgent(threading.Thread):
    """Neighbour sync: on ``Grant(0)`` agent ``i`` sends its progress acknowledgements (or
    its crash notice at ``crash_at``), then waits for ``Grant(n_ticks)``."""

    def __init__(self, hub: Hub, i: int, n_ticks: int, crash_at: int | None = None):
        super().__init__(daemon=True, name=f"progress-agent-{i}")
        self.i, self.n_ticks, self.crash_at, self.cod = i, n_ticks, crash_at, _cod()
        bus = hub.transport()
        self.inbox = Inbox()
        bus.feed(KEYS.grant, self.inbox.put)
        self.ack = bus.publisher(KEYS.ack(i)).put
        self.ticks: list[int] = []

    def run(self) -> None:
        for _ in range(2):
            msg = self.cod.decode(self.inbox.get(timeout=AGENT_WAIT).payload.to_bytes())
            self.ticks.append(msg.tick)
            if msg.tick:
                return
            if self.crash_at is not None:
                self.ack(self.cod.encode(codec.Ack(RUN, self.i, self.crash_at, False, 0)))
                return
            for k in range(self.n_ticks):
                if protocol.progress_due(k, self.n_ticks):
                    self.ack(self.cod.encode(codec.Ack(RUN, self.i, k, False, 0)))


def test_the_neighbour_clock_follows_progress_until_every_agent_is_done(hub):
    n_ticks = protocol.PROGRESS_EVERY + 2
    env = Clocked(hub, 2, n_ticks)
    agents = [ProgressAgent(hub, i, n_ticks) for i in range(2)]
    for a in agents:
        a.start()
    replay = hub.transport().publisher(KEYS.ack(0)).put
    replay(_cod().encode(codec.Ack(RUN, 5, 0, False, 0)))            # no agent 5
    clock = NeighbourClock(env.schedule, env.wire, env.duties, env.counters)
    clock.run()
    assert clock.tick == n_ticks and clock.last == [n_ticks - 1, n_ticks - 1]
    clock.finish()
    for a in agents:
        a.join(AGENT_WAIT)
    env.close()
    assert [a.ticks for a in agents] == [[0, n_ticks]] * 2
    c = env.counters
    assert c.grants_sent == 1 and c.collects_sent == 1 and c.acks_received == 4
    assert env.cod.counts() == {"sender": 1}


def test_a_neighbour_crash_is_settled_once_its_listeners_are_past_it(hub):
    env = Clocked(hub, 2, 3, crash_at={1: 1})
    agents = [ProgressAgent(hub, 0, 3), ProgressAgent(hub, 1, 3, crash_at=1)]
    for a in agents:
        a.start()
    clock = NeighbourClock(env.schedule, env.wire, env.duties, env.counters)
    clock.run()
    clock.finish()
    for a in agents:
        a.join(AGENT_WAIT)
    env.close()
    assert env.crashes == [([1], 1)] and clock.doomed == {}
