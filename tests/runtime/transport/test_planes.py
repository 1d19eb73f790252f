"""The two traffic planes (issue 12): the control plane carries the States and nothing else,
the clock plane everything only the lock-step simulation needs, each on its own sessions
(in process: its own hub); ``traffic.json``'s ``planes`` add up to the wire totals, and the
in-process engine's traffic model predicts the same message counts per plane."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from zenform.agents.scenario import load_scenario
from zenform.runtime.launch.in_process import run_in_process
from zenform.runtime.launch.launcher import run_distributed
from zenform.runtime.launch.options import Credentials, Output, Topology
from zenform.runtime.launch.outcome import assemble_run
from zenform.runtime.lockstep.options import ClockOptions
from zenform.runtime.results.traffic_model import periodic_baseline
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.transport.bus import CLOCK, CONTROL
from zenform.runtime.transport.memory import Hub
from zenform.runtime.wire import codec
from zenform.runtime.wire.keys import Keys
from zenform_dummy_agent import DummyAgent, ring

PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"
SYNCS = ["coordinator", "neighbours"]


def check_planes_add_up(t: dict) -> None:
    control, clock = t["planes"]["control"], t["planes"]["clock"]
    assert t["traffic_version"] == 3
    assert control["messages"] + clock["messages"] == t["state_messages_sent"] + t["sync_messages"]
    assert control["payload_bytes"] + clock["payload_bytes"] == t["state_payload_bytes"] + t["sync_payload_bytes"]
    assert control["messages"] == t["state_messages_sent"] > 0
    assert clock["messages"] == clock["grants"] + clock["acks"] + clock["tick_notes"]
    assert clock["admin"]["results"] == t["n_followers"] and clock["admin"]["stops"] == 1
    assert "state_messages_delivered" not in t
    assert t["state_messages_accepted"] == t["state_messages_offered"] - t["state_messages_dropped"]
    assert "ratio_to_periodic" not in t


def check_model_agrees(scenario, run, sync: str) -> None:
    """The in-process engine's traffic model (``zenform sim``) and the run count alike."""
    model = periodic_baseline(scenario, [run.trigger_ticks[i] for i in range(scenario.n_followers)], sync)
    for plane in ("control", "clock"):
        assert model["planes"][plane]["messages"] == run.traffic["planes"][plane]["messages"], plane
    for key in ("grants", "acks", "tick_notes"):
        assert model["planes"]["clock"][key] == run.traffic["planes"]["clock"][key], key
    assert model["planes"]["control"]["deliveries"] == run.traffic["planes"]["control"]["deliveries"]


def kinds(tapped, run_id: str) -> dict[str, int]:
    """What a tap saw, by message type (every payload must be a valid message of the run)."""
    cod = codec.Codec(run_id, codec.insecure_secret(run_id))
    out: dict[str, int] = {}
    for _, payload in tapped:
        name = type(cod.decode(payload, codec.MAX_RESULT)).__name__
        out[name] = out.get(name, 0) + 1
    return out


@pytest.mark.parametrize("sync", SYNCS)
def test_in_process_planes_are_apart_and_add_up(sync):
    scenario = ring(5, 300)
    hubs = {CONTROL: Hub(tap=True), CLOCK: Hub(tap=True)}
    report = run_in_process(scenario, agent_factory=DummyAgent, sync=sync, hubs=hubs, threads=2)
    run = assemble_run(scenario, report, endpoint="inproc", processes=[], wall_s=0.0)
    t = run.traffic
    check_planes_add_up(t)
    check_model_agrees(scenario, run, sync)
    keys = Keys("inproc")
    control = kinds(hubs[CONTROL].tapped, "inproc")
    clock = kinds(hubs[CLOCK].tapped, "inproc")
    # the control plane carries States on state keys and nothing else; the clock plane no State
    assert control == {"State": t["planes"]["control"]["messages"]}
    assert all(key == keys.state(keys.agent_of(key)) for key, _ in hubs[CONTROL].tapped)
    assert "State" not in clock
    admin = t["planes"]["clock"]["admin"]
    assert clock.get("Result") == admin["results"] and clock.get("Stop") == admin["stops"]
    assert clock.get("Grant", 0) + clock.get("Ack", 0) == t["planes"]["clock"]["messages"] + admin["collects"]
    assert admin["collects"] == (1 if sync == "neighbours" else 0)
    assert hubs[CONTROL].sent["messages"] == t["planes"]["control"]["messages"]
    assert hubs[CONTROL].sent["payload_bytes"] == t["planes"]["control"]["payload_bytes"]


class _Tap:
    """A Zenoh client on one plane's router subscribing every key of the run."""

    def __init__(self, endpoint: str, run_id: str):
        self.session = transport.open_client(endpoint)
        self.sub = transport.subscriber(self.session, f"{Keys(run_id).prefix}/**")
        self.seen: list[tuple[str, bytes]] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            sample = self.sub.try_recv()
            if sample is None:
                self.stop.wait(0.002)
                continue
            self.seen.append((str(sample.key_expr), sample.payload.to_bytes()))

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.session.close()


def by_kind(seen, cod) -> dict[str, int]:
    out: dict[str, int] = {}
    for _, payload in seen:
        name = type(cod.decode(payload, codec.MAX_RESULT)).__name__
        out[name] = out.get(name, 0) + 1
    return out


@pytest.mark.zenoh
@pytest.mark.parametrize("sync", SYNCS)
def test_a_tap_on_each_router_sees_only_its_plane(sync, tmp_path):
    """Client mode: one router per plane; a subscriber on ``**`` of each sees the States on
    the control router only, and no State on the clock router; ``traffic.json`` has the
    planes with their own kernel bytes, and the traffic model agrees."""
    scenario = load_scenario(PAPER, ["time.duration=0.3"])
    secret = codec.new_secret()
    taps = {}

    def on_start(info):
        for plane, endpoint in info["endpoints"].items():
            taps[plane] = _Tap(endpoint, info["run_id"])

    try:
        run = run_distributed(scenario, clock=ClockOptions(sync), output=Output(tmp_path / "run", figures=False),
                              credentials=Credentials(secret=secret), on_start=on_start)
    finally:
        for tap in taps.values():
            tap.close()
    cod = codec.Codec(run.run_id, secret)
    control, clock = by_kind(taps[CONTROL].seen, cod), by_kind(taps[CLOCK].seen, cod)
    assert set(control) == {"State"} and control["State"] > 0
    assert all(key.endswith("/state") for key, _ in taps[CONTROL].seen)
    assert "State" not in clock and clock.get("Ack", 0) > 0 and clock.get("Result") == 4
    t = json.loads((tmp_path / "run" / "traffic.json").read_text())
    check_planes_add_up(t)
    check_model_agrees(scenario, run, sync)
    for plane in ("control", "clock"):
        assert t["planes"][plane]["kernel_bytes"] > 0, plane
    assert t["planes"]["control"]["kernel_bytes"] + t["planes"]["clock"]["kernel_bytes"] == t["kernel_bytes"]
    # the control plane's kernel bytes carry the States (at least once in, once out per
    # listener) and none of the clock's messages
    assert t["planes"]["control"]["kernel_bytes"] >= t["state_payload_bytes"] + t["state_payload_bytes_delivered"]


@pytest.mark.zenoh
@pytest.mark.parametrize("sync, per", [("coordinator", None), ("neighbours", 2)])
def test_peer_mesh_measures_each_plane(sync, per):
    scenario = ring(4, 300)
    run = run_distributed(scenario, agent_factory=DummyAgent, topology=Topology(mode="peer", agents_per_process=per),
                          clock=ClockOptions(sync))
    t = run.traffic
    check_planes_add_up(t)
    check_model_agrees(scenario, run, sync)
    for plane in ("control", "clock"):
        assert t["planes"][plane]["kernel_bytes"] > 0, plane
    assert t["planes"]["control"]["kernel_bytes"] >= t["state_payload_bytes"]


@pytest.mark.parametrize("sync", SYNCS)
def test_traffic_model_counts_a_crash_and_loss_like_the_run(sync):
    """The paper's law with loss and a crash, in process: the clock plane stops at the crash
    tick for the crashed agent, in the model as in the run; drops change only what is
    accepted, never what crosses the control plane."""
    scenario = load_scenario(PAPER, ["time.duration=0.2", "faults.loss=0.3", "faults.crash=[{agent=1, time=0.1}]"])
    # a thread per node: a crashed node waits for the Stop, as its process would for SIGKILL
    report = run_in_process(scenario, sync=sync, threads=scenario.n_followers)
    run = assemble_run(scenario, report, endpoint="inproc", processes=[], wall_s=0.0)
    t = run.traffic
    check_planes_add_up(t)
    check_model_agrees(scenario, run, sync)
    assert t["per_agent"]["1"]["crashed_at_tick"] == 100
    assert t["state_messages_dropped"] > 0
    assert t["state_messages_accepted"] < t["state_messages_offered"]


def test_one_thread_driving_every_node_gets_past_the_last_grant():
    """Scale mode in one thread under neighbour sync, with n_ticks a multiple of the Stop
    poll: the Grant(n_ticks) that releases the Results is not taken for foreign traffic."""
    from zenform.runtime.wire.protocol import STOP_POLL_EVERY

    scenario = ring(4, 20 * STOP_POLL_EVERY)
    report = run_in_process(scenario, agent_factory=DummyAgent, sync="neighbours", threads=1, wait_timeout=10.0)
    run = assemble_run(scenario, report, endpoint="inproc", processes=[], wall_s=0.0)
    assert run.traffic["planes"]["clock"]["admin"]["collects"] == 1
    assert sorted(run.histories) == [0, 1, 2, 3]
