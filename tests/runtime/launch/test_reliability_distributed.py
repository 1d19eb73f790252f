"""Hostile traffic, crashes and the partial record, over real Zenoh on loopback.

A rogue session on the run's router (forgeries, garbage, replays, protocol violations sealed
with the real key) changes no trajectory and every rejection is counted by kind; a killed
agent, coordinator or router ends the run (or makes the agents exit) within a bounded time,
naming who went; an aborted run keeps what the agents recorded. Free ports only; every
process a test starts is reaped by it."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import time

import numpy as np
import pytest

from tests.runtime.launch.test_runtime_distributed import alive, check_equal_to_reference, in_process, wait_until
from zenform.runtime.errors import AgentLost, TransportError
from zenform.runtime.launch.agent_process import agent_main
from zenform.runtime.launch.launcher import run_distributed
from zenform.runtime.launch.options import Credentials, Output, Topology
from zenform.runtime.launch.spawn import NodeSpec, ProcessSpec
from zenform.runtime.launch.standalone import run_coordinator, run_router
from zenform.runtime.lockstep.options import ClockOptions, Progress, Timeouts
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys
from zenform_dummy_agent import DummyAgent, ring
from zenform_rogue import rogue_main

pytestmark = pytest.mark.zenoh
CTX = mp.get_context("spawn")


def reap(*procs) -> None:
    for p in procs:
        if p is not None and p.is_alive():
            p.kill()
        if p is not None:
            p.join(timeout=5)


@pytest.mark.parametrize("sync", ["coordinator", "neighbours"])
def test_rogue_session_changes_nothing_and_is_counted(tmp_path, sync):
    scenario = ring(4, 2500)
    secret = codec.new_secret()
    stop = CTX.Event()
    box, counts = {}, {}

    def on_start(info):
        # the rogue holds the key too, to show that even sealed protocol violations are refused;
        # one on each plane's router (the States travel on the control plane's only)
        for plane, endpoint in info["endpoints"].items():
            counts[plane] = CTX.Value("q", 0)
            box[plane] = CTX.Process(target=rogue_main, args=(endpoint, info["run_id"], 4, stop, counts[plane]),
                                     kwargs={"insider_secret": secret}, daemon=True)
            box[plane].start()

    try:
        run = run_distributed(scenario, agent_factory=DummyAgent, clock=ClockOptions(sync),
                              credentials=Credentials(secret=secret), on_start=on_start)
    finally:
        stop.set()
        reap(*box.values())
    # the raw value: a rogue killed by ``reap`` while it held the Value's lock would block ``.value``
    sent = type("Sent", (), {"value": sum(c.get_obj().value for c in counts.values())})
    check_equal_to_reference(scenario, run, sync)    # bit-identical, trigger ticks and traffic
    traffic = run.traffic
    rejected = traffic["rejected"]
    for kind in ("mac", "garbage", "truncated", "oversized", "version", "replay", "sender", "tick",
                 "nonfinite", "run_id"):
        assert rejected.get(kind, 0) > 0, (kind, rejected)
    assert set(rejected) <= set(codec.REJECT_KINDS)
    assert traffic["rejected_total"] == sum(rejected.values()) <= sent.value * 4   # <= fan-out 4
    assert traffic["rejected_by_receiver"]["coordinator"].get("mac", 0) > 0
    assert all(traffic["per_agent"][str(i)]["rejected"] for i in range(4))


def test_clean_run_rejects_nothing():
    run = run_distributed(ring(3, 200), agent_factory=DummyAgent)
    assert run.traffic["rejected"] == {} and run.traffic["rejected_total"] == 0


@pytest.mark.parametrize("sync", ["coordinator", "neighbours"])
def test_killed_agent_keeps_the_partial_record(tmp_path, sync):
    scenario = ring(4, 20_000)
    started, killed = {}, []

    def progress(d):
        if not killed and d["tick"] > 200:
            os.kill([p["pid"] for p in started["processes"] if p.get("index") == 2][0], signal.SIGKILL)
            killed.append(d["tick"])

    with pytest.raises(AgentLost, match=r"agent 2 lost at tick \d+"):
        run_distributed(scenario, agent_factory=DummyAgent, clock=ClockOptions(sync),
                        progress=Progress(progress, interval=0.1), output=Output(tmp_path / "run", figures=False),
                        on_start=started.update)
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["complete"] is False and "agent 2" in manifest["error"]
    part = manifest["partial"]
    assert part["agents"] == [0, 1, 3]
    with np.load(tmp_path / "run" / "partial.npz") as z:
        for i in (0, 1, 3):
            last = part["last_tick"][str(i)]
            assert last >= killed[0] - 1
            x = z[f"x.{i}"]
            assert np.isfinite(x[: last + 1]).all() and np.isnan(x[last + 2:]).all()
    # what was kept is the run as far as it went: equal to the reference on those ticks
    short = ring(4, part["coordinator_tick"])   # the same agents, stopped where the run stopped
    agents, _ = in_process(short)
    with np.load(tmp_path / "run" / "partial.npz") as z:
        for i in (0, 1, 3):
            k = part["coordinator_tick"]
            assert np.array_equal(z[f"x.{i}"][: k + 1], agents[i].history()["x"][: k + 1]), i
    for p in started["processes"]:
        if p["role"] == "agent":
            assert not alive(p["pid"])


def _router_process():
    endpoint = transport.loopback_endpoint()
    p = CTX.Process(target=run_router, args=([endpoint],), daemon=True)
    p.start()
    return p, endpoint


def _watch_ticks(endpoint, run_id, secret, at_least: int, timeout: float) -> None:
    """Block until a grant of tick >= ``at_least`` passes through the router (bounded)."""
    cod = codec.Codec(run_id, secret)
    with transport.open_client(endpoint) as s:
        sub = transport.subscriber(s, Keys(run_id).grant)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            sample = sub.try_recv()
            if sample is None:
                time.sleep(0.005)
                continue
            msg = cod.decode(sample.payload.to_bytes())
            if type(msg) is codec.Grant and msg.tick >= at_least:
                return
    raise AssertionError(f"no grant of tick {at_least} within {timeout} s")


def test_killed_coordinator_makes_every_agent_exit():
    scenario, run_id, secret = ring(3, 10**6), "coord-kill", codec.new_secret()
    router, endpoint = _router_process()
    coord, agents = None, []
    try:
        coord = CTX.Process(target=run_coordinator, args=(scenario,), daemon=True,
                            kwargs={"credentials": Credentials(run_id, secret),
                                    "topology": Topology(connect=[endpoint])})
        coord.start()
        for i in range(3):
            spec = ProcessSpec(scenario, [NodeSpec(i, Credentials(run_id, secret), DummyAgent,
                                                   ClockOptions(timeouts=Timeouts(startup=60.0, wait=60.0)),
                                                   connect=[endpoint])], die_with_parent=True)
            agents.append(CTX.Process(target=agent_main, args=(spec,)))
            agents[-1].start()
        _watch_ticks(endpoint, run_id, secret, 100, 60.0)
        os.kill(coord.pid, signal.SIGKILL)
        t0 = time.monotonic()
        for p in agents:
            p.join(timeout=10)
        # the agents' own wait is 60 s: they left because the coordinator's token went
        assert time.monotonic() - t0 < 5.0
        assert [p.exitcode for p in agents] == [3, 3, 3]
    finally:
        reap(coord, *agents, router)


def test_killed_router_is_detected_by_all(tmp_path):
    router, endpoint = _router_process()
    started, killed = {}, []

    def progress(d):
        if not killed and d["tick"] > 100:
            os.kill(router.pid, signal.SIGKILL)
            killed.append(time.monotonic())

    try:
        with pytest.raises(TransportError) as info:
            run_distributed(ring(3, 10**6), agent_factory=DummyAgent, topology=Topology(connect=endpoint),
                            clock=ClockOptions(timeouts=Timeouts(wait=30.0)),
                            progress=Progress(progress, interval=0.1), output=Output(tmp_path / "run", figures=False),
                            on_start=started.update)
        assert time.monotonic() - killed[0] < 5.0      # well inside the 30 s wait timeout
        assert "router" in str(info.value), info.value
    finally:
        reap(router)
    pids = [p["pid"] for p in started["processes"] if p["role"] == "agent"]
    wait_until(lambda: not any(alive(pid) for pid in pids), 5.0, "the agents to exit")
    assert json.loads((tmp_path / "run" / "manifest.json").read_text())["complete"] is False
