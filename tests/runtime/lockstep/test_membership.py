"""``admission.Membership`` on the in-process transport: a sealed Hello admits, anything
else on the Hello key is counted and admits nobody, a token is only a hint, and an admitted
agent's token lost mid-run fails the run unless it crashed on schedule."""

from __future__ import annotations

import time

import pytest

from zenform.runtime.errors import AgentLost, StartupTimeout
from zenform.runtime.lockstep.admission import HELLO_BATCH, Membership
from zenform.runtime.transport.bus import Inbox, Watchdog
from zenform.runtime.transport.memory import Hub
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys

RUN = "members"
KEYS = Keys(RUN)


@pytest.fixture
def hub():
    return Hub()


def _cod(run_id: str = RUN, secret: bytes | None = None) -> codec.Codec:
    return codec.Codec(run_id, codec.insecure_secret(run_id) if secret is None else secret)


def _members(hub, n: int, tick=lambda: None):
    bus = hub.transport()
    cod = _cod()
    return Membership(bus, KEYS, cod, n, tick=tick), bus.subscriber(KEYS.all_hellos), cod


def _until(members: Membership, holds, timeout: float = 5.0) -> bool:
    """Wait (bounded) on the membership's condition until ``holds()``."""
    with members.cond:
        return members.cond.wait_for(holds, timeout)


def test_sealed_hellos_admit_and_foreign_traffic_is_counted(hub):
    members, hellos, cod = _members(hub, 3)
    agent = hub.transport()
    put = {i: agent.publisher(KEYS.hello(i)).put for i in range(3)}
    put[0](cod.encode(codec.Hello(RUN, 0)))
    put[0](cod.encode(codec.Hello(RUN, 0)))                      # a repeat: not foreign
    put[1](cod.encode(codec.Hello(RUN, 1)))
    put[2](cod.encode(codec.Hello(RUN, 9)))                      # no agent 9 in this run
    put[2](_cod(secret=b"k" * 32).encode(codec.Hello(RUN, 2)))   # sealed with another key
    put[2](_cod("other").encode(codec.Hello("other", 2)))        # another run's
    put[2](cod.encode(codec.Stop(RUN, True, 0, "no")))           # not a Hello
    put[2](b"\x00" * 40)
    assert members.admit(hellos) is False                        # a short pass: nothing more waits
    assert members.admitted == {0, 1}
    # (the other run's Hello is sealed with its own run's key: a bad tag here)
    assert cod.counts() == {"garbage": 1, "mac": 2, "sender": 1, "unexpected": 1}


def test_a_pass_reads_at_most_a_batch(hub):
    members, hellos, cod = _members(hub, 1)
    junk = hub.transport().publisher(KEYS.hello(0))
    for _ in range(HELLO_BATCH + 5):
        junk.put(b"\x00" * 40)
    assert members.admit(hellos) is True                         # full: more may wait
    assert sum(cod.counts().values()) == HELLO_BATCH
    assert members.admit(hellos) is False
    assert sum(cod.counts().values()) == HELLO_BATCH + 5


def test_every_agent_admitted_starts_the_run(hub):
    members, hellos, cod = _members(hub, 2)
    agent = hub.transport()
    for i in range(2):
        agent.publisher(KEYS.hello(i)).put(cod.encode(codec.Hello(RUN, i)))
    heard = []
    with Watchdog(hub.transport(), cod) as wd:
        members.wait_for_agents(hellos, wd, 5.0, heard.append)
    assert members.running and members.admitted == {0, 1}
    assert heard == []                                           # both were in at the first pass


def test_a_token_without_a_hello_does_not_admit(hub):
    members, hellos, cod = _members(hub, 2)
    agent = hub.transport()
    agent.publisher(KEYS.hello(0)).put(cod.encode(codec.Hello(RUN, 0)))
    agent.token(KEYS.alive_agent(1))                             # agent 1: only a token
    heard = []
    with Watchdog(hub.transport(), cod) as wd:
        members.watch(wd)
        assert _until(members, lambda: 1 in members.present)
        t0 = time.monotonic()
        with pytest.raises(StartupTimeout) as info:
            members.wait_for_agents(hellos, wd, 0.3, heard.append)
    assert time.monotonic() - t0 < 3.0
    assert info.value.missing == ["agent 1"] and info.value.hinted == ["agent 1"]
    assert heard == ["waiting for agents 1/2"] and not members.running


def test_a_failure_reported_during_the_wait_ends_it(hub):
    members, hellos, cod = _members(hub, 1)
    with Watchdog(hub.transport(), cod) as wd:
        wd.fail(RuntimeError("a child died"))
        members.wake()
        with pytest.raises(RuntimeError, match="a child died"):
            members.wait_for_agents(hellos, wd, 5.0, lambda text: None)


def _running(hub, n: int, tick):
    """Every agent admitted and its alive token up; the run going."""
    members, hellos, cod = _members(hub, n, tick)
    agents = [hub.transport() for _ in range(n)]
    tokens = [a.token(KEYS.alive_agent(i)) for i, a in enumerate(agents)]
    for i, a in enumerate(agents):
        a.publisher(KEYS.hello(i)).put(cod.encode(codec.Hello(RUN, i)))
    return members, hellos, cod, tokens


def test_an_admitted_agent_lost_mid_run_fails_it_unless_it_crashed(hub):
    members, hellos, cod, tokens = _running(hub, 3, tick=lambda: 5)
    with Watchdog(hub.transport(), cod) as wd:
        members.watch(wd)
        members.wait_for_agents(hellos, wd, 5.0, lambda text: None)
        assert _until(members, lambda: members.present == {0, 1, 2})
        members.mark_dead(2)
        tokens[2].undeclare()                                    # crashed on schedule: no failure
        assert _until(members, lambda: 2 not in members.present)
        assert wd.failures == []
        tokens[0].undeclare()
        assert _until(members, lambda: 0 not in members.present)
        with pytest.raises(AgentLost, match="agent 0 lost at tick 5: its liveliness token disappeared"):
            wd.next(Inbox(), time.monotonic() + 5)
        members.stop()
        tokens[1].undeclare()                                    # after the run: no failure
        assert _until(members, lambda: not members.present)
    assert len(wd.failures) == 1
    members.linger(5.0)                                          # nobody left: returns at once


def test_a_token_lost_before_the_run_is_no_failure(hub):
    members, hellos, cod, tokens = _running(hub, 2, tick=lambda: None)
    with Watchdog(hub.transport(), cod) as wd:
        members.watch(wd)
        assert _until(members, lambda: members.present == {0, 1})
        tokens[0].undeclare()
        assert _until(members, lambda: members.present == {1})
    assert wd.failures == [] and not members.running
