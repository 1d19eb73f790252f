"""The distributed runtime over real Zenoh on loopback: lock-step semantics, accounting,
membership and failure, clean shutdown. Free ports only; every process is reaped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from zenform.runtime.errors import AgentFailed, AgentLost, StartupTimeout
from zenform.runtime.launch.agent_process import agent_main
from zenform.runtime.launch.launcher import run_distributed
from zenform.runtime.launch.options import Credentials, Topology
from zenform.runtime.launch.spawn import NodeSpec, ProcessSpec
from zenform.runtime.lockstep.coordinator import Coordinator
from zenform.runtime.lockstep.options import ClockOptions, Progress, Timeouts
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys
from zenform_dummy_agent import DummyAgent, DummyScenario, ring

pytestmark = pytest.mark.zenoh
HERE = Path(__file__).resolve().parents[3] / "tests" / "programs"   # the dummy agent
SECRET = bytes(range(32))     # a fixed test key; the launcher makes a fresh one per run


def in_process(scenario, factory=DummyAgent):
    """The reference semantics: a broadcast at the end of tick k is held from tick k+1 on."""
    agents = [factory(scenario, i) for i in range(scenario.n_followers)]
    last = [a.initial_broadcast() for a in agents]
    sent = {i: 0 for i in range(len(agents))}
    for k in range(scenario.n_ticks):
        held = [np.array([last[j] for j in a.neighbours]).reshape(-1, 6) for a in agents]
        fired = [a.step(k, h) for a, h in zip(agents, held)]
        for i, f in enumerate(fired):
            if f:
                last[i] = agents[i].broadcast()
                sent[i] += 1
    return agents, sent


def directed_graph() -> DummyScenario:
    """Five followers, asymmetric listening (a chain with a shortcut), no self-links."""
    a = np.zeros((5, 5))
    for i, j in [(1, 0), (2, 1), (3, 2), (4, 3), (0, 4), (3, 0), (4, 1)]:
        a[i, j] = 1.0
    return DummyScenario(a, 250, seed=7, threshold=0.03)


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def wait_until(cond, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def check_equal_to_reference(scenario, run, sync: str = "coordinator"):
    agents, sent = in_process(scenario)
    for i, a in enumerate(agents):
        for name, ref in a.history().items():
            # bit-identical: the same code on the same float64 inputs in the same order
            assert np.array_equal(run.histories[i][name], ref, equal_nan=True), (i, name)
        assert run.trigger_ticks[i] == a.trigger_ticks
    t = run.traffic
    assert t["state_messages_sent"] == sum(len(a.trigger_ticks) for a in agents) == sum(sent.values())
    for i, a in enumerate(agents):
        assert t["per_agent"][str(i)]["state_messages_sent"] == len(a.trigger_ticks)
    for link in t["per_link"].values():
        assert link["delivered"] == link["sent"] == len(agents[link["sender"]].trigger_ticks)
    assert t["state_messages_offered"] == sum(link["sent"] for link in t["per_link"].values())
    n, n_ticks = scenario.n_followers, scenario.n_ticks
    assert t["periodic_baseline_messages"] == n * n_ticks
    if sync == "coordinator":
        assert t["sync"]["acks_sent"] == n * n_ticks and t["sync"]["grants_sent"] == n_ticks + 1
    else:   # neighbour sync: one grant; a quiet note per agent-tick without a State (clock
        # plane; a State stands for its tick's note), progress acks
        from zenform.runtime.wire.protocol import PROGRESS_EVERY
        progress = n * (n_ticks // PROGRESS_EVERY + (1 if n_ticks % PROGRESS_EVERY else 0))
        quiet = n * n_ticks - t["state_messages_sent"]
        assert t["sync"]["grants_sent"] == 1
        assert t["sync"]["acks_sent"] == quiet + progress
        assert t["sync"]["tick_notes_sent"] == quiet
    assert 0 < t["state_messages_sent"] < t["periodic_baseline_messages"]


@pytest.mark.parametrize("mode", ["peer", "client"])
@pytest.mark.parametrize("scenario", [ring(4, 300), directed_graph()], ids=["ring4", "directed5"])
def test_distributed_equals_in_process(scenario, mode):
    seen = []
    run = run_distributed(scenario, agent_factory=DummyAgent, topology=Topology(mode=mode),
                          clock=ClockOptions(timeouts=Timeouts(wait=10.0)),
                          progress=Progress(seen.append, interval=0.0))
    check_equal_to_reference(scenario, run)
    assert seen and seen[-1]["tick"] == scenario.n_ticks
    assert seen[-1]["state_messages"] == run.traffic["state_messages_sent"]
    assert seen[-1]["state_bytes"] == run.traffic["state_payload_bytes"]
    assert run.traffic["kernel_bytes"] > run.traffic["state_payload_bytes"]
    roles = [p["role"] for p in run.processes]
    assert roles.count("agent") == scenario.n_followers
    assert ("router" in roles) == (mode == "client")
    for p in run.processes:
        if p["role"] == "agent":
            assert not alive(p["pid"])


def test_killed_agent_ends_the_run_naming_it():
    scenario = ring(4, 10**6)
    started = {}
    killed_at = []

    def progress(d):
        if not killed_at:
            victim = [p["pid"] for p in started["processes"] if p.get("index") == 2][0]
            os.kill(victim, signal.SIGKILL)
            killed_at.append(time.monotonic())

    with pytest.raises(AgentLost, match=r"agent 2 lost at tick \d+") as info:
        run_distributed(scenario, agent_factory=DummyAgent, clock=ClockOptions(timeouts=Timeouts(wait=10.0)),
                        progress=Progress(progress, interval=0.2), on_start=started.update)
    assert time.monotonic() - killed_at[0] < 5.0   # seconds, not the 10 s wait timeout
    assert info.value.agent == 2 and info.value.tick is not None
    for p in started["processes"]:
        if p["role"] == "agent":
            assert not alive(p["pid"]), p


def test_missing_owed_state_is_an_error_naming_sender_receiver_and_tick():
    """A fake agent 1 acknowledges broadcasts it never sends: agent 0 must not compute."""
    scenario = ring(2, 50)
    endpoint = transport.loopback_endpoint()
    keys = Keys("fake-run")
    cod = codec.Codec(keys.run_id, SECRET)
    with transport.open_router(endpoint) as router:
        coord = Coordinator(router, scenario, run_id=keys.run_id, clock=ClockOptions(timeouts=Timeouts(60, 5)),
                            secret=SECRET)
        p = transport_process(scenario, endpoint, keys.run_id, wait_timeout=0.5)

        def fake():
            with transport.open_client(endpoint) as s:
                grants = transport.subscriber(s, keys.grant)
                ack = transport.publisher(s, keys.ack(1))
                control = s.liveliness().declare_token(keys.alive_control(1))   # both planes' tokens
                token = s.liveliness().declare_token(keys.alive_agent(1))
                ready = s.liveliness().declare_token(keys.ready_agent(1))
                transport.publisher(s, keys.hello(1)).put(cod.encode(codec.Hello(keys.run_id, 1)))
                while True:
                    m = cod.decode(grants.recv().payload.to_bytes())
                    if type(m) is codec.Stop:
                        break
                    ack.put(cod.encode(codec.Ack(keys.run_id, 1, m.tick, True, m.tick + 1)))
                ready.undeclare()
                token.undeclare()
                control.undeclare()

        t = threading.Thread(target=fake)
        t.start()
        try:
            with pytest.raises(AgentFailed, match="state broadcast from agent 1 to agent 0 for tick 0"):
                coord.run()
        finally:
            t.join(timeout=10)
            p.join(timeout=10)
            if p.is_alive():
                p.kill()
                p.join()
    assert not t.is_alive()


def transport_process(scenario, endpoint, run_id, wait_timeout):
    import multiprocessing as mp
    spec = ProcessSpec(scenario, [NodeSpec(0, Credentials(run_id, SECRET), DummyAgent,
                                           ClockOptions(timeouts=Timeouts(startup=60, wait=wait_timeout)),
                                           connect=[endpoint])], die_with_parent=True)
    p = mp.get_context("spawn").Process(target=agent_main, args=(spec,))
    p.start()
    return p


def test_startup_timeout_names_the_missing_agents():
    with transport.open_router(transport.loopback_endpoint()) as router:
        coord = Coordinator(router, ring(3, 10), run_id="nobody", clock=ClockOptions(timeouts=Timeouts(startup=0.5)))
        with pytest.raises(StartupTimeout, match="agent 0, agent 1, agent 2 not present"):
            coord.run()


def test_two_runs_on_one_router_do_not_interfere():
    a, b = ring(4, 200, seed=1), ring(3, 300, seed=2)
    out, errors = {}, []
    endpoint = transport.loopback_endpoint()
    with transport.open_router(endpoint):
        def go(name, scn):
            try:
                out[name] = run_distributed(scn, agent_factory=DummyAgent,
                                            topology=Topology(mode="client", connect=endpoint),
                                            credentials=Credentials(run_id=f"two-{name}"))
            except Exception as exc:  # reported below
                errors.append(exc)

        threads = [threading.Thread(target=go, args=(n, s)) for n, s in (("a", a), ("b", b))]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=60)
    assert not errors, errors
    check_equal_to_reference(a, out["a"])
    check_equal_to_reference(b, out["b"])
    assert out["a"].traffic["kernel_bytes"] is None   # the router is not the launcher's


LAUNCHER = """
import json, sys
sys.path.insert(0, {here!r})
from zenform_dummy_agent import DummyAgent, ring
from zenform.runtime.launch.launcher import run_distributed
from zenform.runtime.lockstep.options import Progress
if __name__ == "__main__":
    def started(info):
        print(json.dumps(info["processes"]), flush=True)
    def progress(d):
        print("tick", d["tick"], flush=True)
    run_distributed(ring(4, 10**6), agent_factory=DummyAgent, progress=Progress(progress, interval=0.2),
                    on_start=started)
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_no_orphans_after_interrupting_the_launcher(tmp_path, sig, reaped):
    script = tmp_path / "launch.py"
    script.write_text(LAUNCHER.format(here=str(HERE)))
    proc = reaped(subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True))
    processes = json.loads(proc.stdout.readline())
    line = proc.stdout.readline()   # the first progress line: ticks are running
    assert line.startswith("tick"), line + proc.stderr.read()
    proc.send_signal(sig)
    t0 = time.monotonic()
    proc.wait(timeout=10)
    assert time.monotonic() - t0 < 5.0
    assert proc.returncode != 0
    pids = [p["pid"] for p in processes if p["role"] == "agent"]
    assert len(pids) == 4
    wait_until(lambda: not any(alive(pid) for pid in pids), 5.0, "agent processes to exit")


def test_agent_exits_by_itself_when_the_coordinator_token_goes():
    scenario = ring(2, 100)
    endpoint = transport.loopback_endpoint()
    keys = Keys("lonely")
    with transport.open_router(endpoint) as router:
        alive_agents = router.liveliness().declare_subscriber(
            keys.all_alive_agents, zenoh.handlers.FifoChannel(16), history=True)
        p = transport_process(scenario, endpoint, keys.run_id, wait_timeout=60)
        try:
            token = router.liveliness().declare_token(keys.alive_coordinator)
            # agent 0's listener (agent 1) as tokens, so that agent 0 gets ready and reads the
            # grant (only after a valid grant does the coordinator's token count); held, since a
            # dropped token is undeclared
            _listener = [router.liveliness().declare_token(k)
                         for k in (keys.alive_control(1), keys.alive_agent(1))]
            while str(alive_agents.recv().key_expr) != keys.alive_agent(0):
                pass                     # agent 0 is up and subscribed
            router.put(keys.grant, codec.Codec(keys.run_id, SECRET).encode(codec.Grant(keys.run_id, 0, ())))
            token.undeclare()            # the coordinator vanishes without a Stop
            p.join(timeout=5)            # well inside the agent's 60 s wait timeout
            assert p.exitcode == 3
        finally:
            if p.is_alive():
                p.kill()
            p.join()
