"""Every fault kind and both Section 6 extensions under neighbour sync (``sync="neighbours"``):
the run equals the reference engine (``zenform sim``) bit for bit, with the same fault
events, and the coordinator's view (results, crash entries) equals the grant clock's.

Most cases run the real node and coordinator code in process (``inproc.run_in_process``, one
thread per follower so a crashed node's wait to be killed blocks nobody); three run as real
Zenoh processes, a crash among them a real SIGKILL (``launcher.run_distributed``)."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import assert_same_run
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.launch.in_process import run_in_process
from zenform.runtime.launch.outcome import assemble_run
from zenform.runtime.network import faults
from zenform.runtime.results.rundir import load_fault_events
from zenform.runtime.wire import codec, protocol

PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"
# 0.3 s: the transient, where every follower broadcasts often (most messages meet a fault)
SHORT = "time.duration=0.3"

CASES = {
    "loss": ["faults.loss=0.3"],
    "bursts": ["faults.burst={p_good_bad=0.2, p_bad_good=0.3, loss_good=0.02, loss_bad=0.8}"],
    "fixed-delay": ["faults.delay_ticks=4"],
    # up to 5 ticks late, so messages overtake each other (superseded ones are events too)
    "random-delay": ["faults.tau_max=0.005", "faults.delay_ticks=1"],
    "outage": ["faults.outages=[{from=0, to=2, start=0.02, end=0.12}]"],
    "partition": ["faults.partitions=[{groups=[[0,1],[2,3]], start=0.05, end=0.15}]"],
    # agent 0 is heard by 1 and 2 (agent 2 hears nobody else): they stop waiting for it
    "crash-heard": ["faults.crash=[{agent=0, time=0.1}]"],
    # two crashes, one at t = 0 (it computes nothing), with loss on the survivors' links
    "crashes": ["faults.crash=[{agent=3, time=0.0}, {agent=1, time=0.064}]", "faults.loss=0.1"],
    # a crash before the last tick (its listeners drain nothing of it at the end), with delays
    "crash-last-tick": ["faults.crash=[{agent=2, time=0.299}]", "faults.tau_max=0.003"],
    "predictor-loss-delay": ["controller.predictor=true", "faults.loss=0.2", "faults.tau_max=0.004"],
    "predictor-delay-mode": ["controller.predictor=delay", "faults.delay_ticks=3"],
    "loss-compensation-linear": ["trigger.loss_compensation=linear", "faults.loss=0.2"],
    # the silence rule forces re-broadcasts every 7 ticks (thresholds too high to trigger)
    "silence": ["trigger.loss_compensation=silence", "trigger.silence_ticks=7", "trigger.eps_x=1e3",
                "trigger.eps_v=1e3", "faults.loss=0.2"],
    "periodic": ["trigger.period_ticks=5", "faults.delay_ticks=2"],
}


def _in_process(scenario, sync: str):
    report = run_in_process(scenario, sync=sync, threads=scenario.n_followers, wait_timeout=20.0)
    return report, assemble_run(scenario, report, endpoint="inproc", processes=[], wall_s=0.0)


def _same_faults(run, ref) -> None:
    assert np.array_equal(run.fault_events, ref.fault_events)
    for key in ("state_messages_dropped", "state_messages_delayed"):
        assert run.traffic[key] == ref.info["faults"][key], key


@pytest.mark.parametrize("name", list(CASES))
def test_every_fault_kind_under_neighbour_sync_equals_the_reference(name):
    scenario = load_scenario(PAPER, [SHORT, *CASES[name]])
    assert not scenario.plain
    ref = run_reference(scenario)
    report, run = _in_process(scenario, protocol.NEIGHBOURS)
    assert_same_run(run.sim_result(scenario), ref)
    _same_faults(run, ref)
    assert report.counters["grants_sent"] == 1            # the agents clocked each other
    kinds = set(ref.fault_events[:, 0].tolist())
    expect = {"loss": faults.LOSS, "bursts": faults.LOSS, "fixed-delay": faults.DELAY,
              "random-delay": faults.SUPERSEDED, "outage": faults.OUTAGE, "partition": faults.OUTAGE,
              "crash-heard": faults.CRASH, "crashes": faults.CRASH, "crash-last-tick": faults.CRASH,
              "predictor-loss-delay": faults.DELAY, "predictor-delay-mode": faults.DELAY,
              "loss-compensation-linear": faults.LOSS, "silence": faults.LOSS, "periodic": faults.DELAY}
    assert expect[name] in kinds, kinds          # the case really exercises its fault
    forced = {"silence": range(6, 300, 7), "periodic": range(4, 300, 5)}   # forced broadcasts only
    if name in forced:
        assert all(t.tolist() == list(forced[name]) for t in ref.trigger_ticks)


@pytest.mark.parametrize("threads", [1, 3])
def test_round_robin_nodes_under_faults(threads):
    """Several nodes driven round-robin by one thread (scale mode's way), six followers on a
    ring, random delays with loss and the predictor: still the reference."""
    scenario = load_scenario(PAPER.parent / "ring6.toml",
                             ["time.duration=0.2", "faults.loss=0.2", "faults.tau_max=0.004",
                              "controller.predictor=true"])
    ref = run_reference(scenario)
    report = run_in_process(scenario, sync=protocol.NEIGHBOURS, threads=threads, wait_timeout=20.0)
    run = assemble_run(scenario, report, endpoint="inproc", processes=[], wall_s=0.0)
    assert_same_run(run.sim_result(scenario), ref)
    _same_faults(run, ref)


def test_crashes_look_the_same_to_the_coordinator_under_both_clocks():
    """Results, crash entries and per-agent traffic are those of the grant clock."""
    scenario = load_scenario(PAPER, [SHORT, *CASES["crashes"]])
    nbr_report, nbr = _in_process(scenario, protocol.NEIGHBOURS)
    grant_report, grant = _in_process(scenario, protocol.COORDINATOR)
    assert nbr_report.counters["crashed"] == grant_report.counters["crashed"] == [
        {"agent": 1, "tick": 64, "time": 64 * scenario.time.tick}, {"agent": 3, "tick": 0, "time": 0.0}]
    assert_same_run(nbr.sim_result(scenario), grant.sim_result(scenario))
    assert np.array_equal(nbr.fault_events, grant.fault_events)
    for a in (1, 3):
        assert nbr_report.results[a].counters["crashed_at_tick"] == grant_report.results[a].counters[
            "crashed_at_tick"]
        assert nbr_report.results[a].counters["last_tick"] == grant_report.results[a].counters["last_tick"]
    for key in ("state_messages_sent", "state_messages_offered", "state_messages_dropped", "crashed"):
        assert nbr.traffic[key] == grant.traffic[key], key
    # the coordinator counted every broadcast, the crashed agents' included
    assert nbr_report.counters["state_messages"] == grant_report.counters["state_messages"] \
        == nbr.traffic["state_messages_sent"]


def test_crash_notice_admission():
    """A crash notice is an Ack of the scheduled crash tick (which the agent never
    computes); an Ack of another tick that is no progress tick stays rejected."""
    notice = codec.Ack("r", 1, 10, False, 4)
    assert protocol.admit_progress(notice, -1, 300, crash_tick=10) is None
    assert protocol.admit_progress(notice, -1, 300) == "tick"
    assert protocol.admit_progress(notice, 299, 300, crash_tick=10) == "replay"
    late = codec.Ack("r", 1, 127, False, 4)        # a progress tick after the crash tick
    assert protocol.admit_progress(late, 63, 300, crash_tick=10) == "tick"
    assert protocol.admit_progress(late, 63, 300) is None
    crash = {1: 10}
    assert protocol.waits_for(crash, 1, 10) and not protocol.waits_for(crash, 1, 11)
    assert protocol.waits_for(crash, 0, 11)


@pytest.mark.zenoh
@pytest.mark.parametrize("name", ["predictor-loss-delay", "crash-heard", "silence"])
def test_neighbour_sync_under_faults_over_zenoh(name, tmp_path):
    """Real processes on loopback: the record on disk equals the reference; the crash is a
    real SIGKILL, entered as under the grant clock."""
    from zenform.runtime.launch.launcher import run_distributed
    from zenform.runtime.launch.options import Output
    from zenform.runtime.lockstep.options import ClockOptions

    scenario = load_scenario(PAPER, [SHORT, *CASES[name]])
    ref = run_reference(scenario)
    run = run_distributed(scenario, clock=ClockOptions(protocol.NEIGHBOURS),
                          output=Output(tmp_path / "run", figures=False))
    assert_same_run(run.sim_result(scenario), ref)
    _same_faults(run, ref)
    assert np.array_equal(load_fault_events(tmp_path / "run"), ref.fault_events)
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["complete"] is True and manifest["sync"] == protocol.NEIGHBOURS
    if name == "crash-heard":
        killed = [p for p in manifest["processes"] if p.get("crashed")]
        assert [(p["index"], p["signal"], p["killed_at_tick"]) for p in killed] == [(0, "SIGKILL", 100)]
        traffic = json.loads((tmp_path / "run" / "traffic.json").read_text())
        assert [(c["agent"], c["tick"], c["exitcode"]) for c in traffic["crashed"]] == [(0, 100, -9)]
        x = run.sim_result(scenario).x
        assert np.isnan(x[101:, 0]).all() and np.isfinite(x[:, 1:]).all()


@pytest.mark.zenoh
def test_an_abort_after_a_crash_keeps_the_partial_record(tmp_path):
    """An unscheduled loss (agent 2 SIGKILLed by the test) after a scheduled crash (agent 1)
    under neighbour sync: the run aborts naming agent 2, and the partial record holds the
    crashed agent's record and the survivors', each equal to the reference as far as it went."""
    from zenform.runtime.errors import AgentFailed, AgentLost
    from zenform.runtime.launch.launcher import run_distributed
    from zenform.runtime.launch.options import Output
    from zenform.runtime.lockstep.options import ClockOptions, Progress

    scenario = load_scenario(PAPER, ["time.duration=20", "faults.crash=[{agent=1, time=0.05}]",
                                     "faults.loss=0.2"])
    started, killed = {}, []

    def progress(d):
        if not killed and d["tick"] > 300:
            os.kill([p["pid"] for p in started["processes"] if p.get("index") == 2][0], signal.SIGKILL)
            killed.append(d["tick"])

    with pytest.raises((AgentLost, AgentFailed), match="agent 2"):
        run_distributed(scenario, clock=ClockOptions(protocol.NEIGHBOURS), progress=Progress(progress, interval=0.1),
                        output=Output(tmp_path / "run", figures=False), on_start=started.update)
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["complete"] is False and "agent 2" in manifest["error"]
    part = manifest["partial"]
    assert part["agents"] == [0, 1, 3]
    assert part["last_tick"]["1"] == 50                    # the crashed agent's record ends at its crash
    last = max(part["last_tick"].values())
    ref = run_reference(load_scenario(PAPER, [f"time.duration={(last + 2) * scenario.time.tick}",
                                              "faults.crash=[{agent=1, time=0.05}]", "faults.loss=0.2"]))
    with np.load(tmp_path / "run" / "partial.npz") as z:
        for i in (0, 1, 3):
            k = part["last_tick"][str(i)]
            x = z[f"x.{i}"]
            assert np.isfinite(x[: k + 1]).all() and np.isnan(x[k + 2:]).all(), i
            assert np.array_equal(x[: k + 1], ref.x[: k + 1, i]), i
    for p in started["processes"]:
        if p["role"] == "agent":
            assert not Path(f"/proc/{p['pid']}").exists() or _zombie(p["pid"]), p


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"
    except OSError:
        return True
