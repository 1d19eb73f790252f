"""``coordinator.Coordinator`` with its parts (membership, clock, counters) on the in-process
transport and fake agents: the report's counters are the dict they always were, a clock's
tick is the coordinator's, and the membership is its own component."""

from __future__ import annotations

import queue
import threading

import numpy as np

from tests.runtime.lockstep.test_membership import _until
from zenform.runtime.lockstep.admission import Membership
from zenform.runtime.lockstep.clocks import GrantClock
from zenform.runtime.lockstep.coordinator import Coordinator
from zenform.runtime.lockstep.options import ClockOptions, Timeouts
from zenform.runtime.transport.bus import Inbox
from zenform.runtime.transport.memory import Hub
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys
from zenform_dummy_agent import ring

RUN = "parts"
KEYS = Keys(RUN)
#: a fake agent's bound on any one wait: the test fails rather than hangs
AGENT_WAIT = 10.0
#: the order the coordinator's counters have always come in (a plain run, grant clock)
COUNTER_KEYS = ["grants_sent", "grant_bytes", "grant_deliveries", "acks_received", "ack_bytes",
                "state_messages", "state_bytes", "stops_sent", "sync", "wait_s", "startup_s", "ticks_s"]


class FakeAgent(threading.Thread):
    """Agent ``i`` by the protocol: its token and Hello, an Ack for every grant (a broadcast
    at every even tick), its Result on the last grant, then it leaves on the Stop."""

    def __init__(self, hub: Hub, i: int, n_ticks: int):
        super().__init__(daemon=True, name=f"fake-agent-{i}")
        self.i, self.n_ticks, self.cod = i, n_ticks, codec.Codec(RUN, codec.insecure_secret(RUN))
        self.bus = hub.transport()
        self.inbox = Inbox()
        self.bus.feed(KEYS.grant, self.inbox.put)
        self.token = self.bus.token(KEYS.alive_agent(i))
        self.stop: codec.Stop | None = None

    def _next(self):
        """The next grant or Stop; until the first, the Hello again every 50 ms (bounded)."""
        for _ in range(int(AGENT_WAIT / 0.05)):
            if self.hello is not None:
                self.hello(self.cod.encode(codec.Hello(RUN, self.i)))
            try:
                sample = self.inbox.get(timeout=0.05 if self.hello is not None else AGENT_WAIT)
            except queue.Empty:
                continue
            self.hello = None
            return self.cod.decode(sample.payload.to_bytes())
        raise TimeoutError(f"agent {self.i}: no grant")

    def run(self) -> None:
        put = self.bus.publisher
        self.hello = put(KEYS.hello(self.i)).put
        seq = 0
        while True:
            msg = self._next()
            if type(msg) is codec.Stop:
                self.stop = msg
                self.token.undeclare()
                return
            if msg.tick >= self.n_ticks:
                result = codec.Result(RUN, self.i, {"x": np.zeros(2)}, (), {"last_tick": self.n_ticks})
                put(KEYS.result(self.i)).put(self.cod.encode(result))
                continue
            sent = msg.tick % 2 == 0
            seq += sent
            put(KEYS.ack(self.i)).put(self.cod.encode(codec.Ack(RUN, self.i, msg.tick, sent, seq)))


def test_a_run_with_fake_agents_reports_the_counters_as_ever():
    hub = Hub()
    scenario = ring(3, 6)
    n, n_ticks = int(scenario.n_followers), int(scenario.n_ticks)
    coord = Coordinator(hub.transport(), scenario, run_id=RUN, clock=ClockOptions(timeouts=Timeouts(10.0, 10.0)))
    assert isinstance(coord.members, Membership) and coord.tick is None and not coord.running
    agents = [FakeAgent(hub, i, n_ticks) for i in range(n)]
    for a in agents:
        a.start()
    report = coord.run()
    for a in agents:
        a.join(AGENT_WAIT)
    keys = list(report.counters)
    assert keys[:len(COUNTER_KEYS)] == COUNTER_KEYS and keys[-2:] == ["crashed", "rejected"]
    assert set(keys[len(COUNTER_KEYS):-2]) <= {"cpu_main_s", "cpu_other_s"}
    c = report.counters
    assert c["grants_sent"] == n_ticks + 1 and c["acks_received"] == n * n_ticks
    assert c["grant_deliveries"] == n * (n_ticks + 1) and c["stops_sent"] == 1
    assert c["state_messages"] == n * len(range(0, n_ticks, 2)) and c["rejected"] == {}
    assert isinstance(coord.clock, GrantClock) and coord.tick == n_ticks
    assert sorted(report.results) == list(range(n)) and coord.admitted == set(range(n))
    assert all(a.stop is not None and a.stop.ok for a in agents)
    assert _until(coord.members, lambda: not coord.members.present)
