"""Real-time pacing (``--pace R``, ``runtime/lockstep/pacing.py``): the deadlines and the late-tick
accounting as pure functions; paced runs that follow R under both clocks and still equal
``zenform sim``; one agent slowed on purpose, its late tick counted and the agent named.

Wall-clock assertions are lower bounds the waiting guarantees (a paced run cannot finish
before its last tick's start) and generous upper bounds; the counts are the point."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import zenform_slow_agent as slow
from tests.conftest import PAPER, assert_same_run, short_sim_run
from tests.runtime.hosts.test_hosts import router  # noqa: F401  (the fixture: a router on a free loopback port)
from zenform.cli.main import app
from zenform.runtime.launch.launcher import run_distributed
from zenform.runtime.launch.options import Output
from zenform.runtime.lockstep import pacing
from zenform.runtime.lockstep.options import ClockOptions, Pacing
from zenform.runtime.results.rundir import load_manifest_and_result
from zenform.runtime.wire import codec
from zenform_dummy_agent import DummyAgent, ring

runner = CliRunner()
SIM_S = 0.3          # 300 ticks of the paper scenario
SLOW_RATE = 0.5      # so a paced run lasts at least SIM_S / SLOW_RATE = 0.6 s of wall time


# ----------------------------------------------------------------------------- pure functions

def test_rate_and_tolerance_are_checked():
    assert pacing.check_rate(None) is None and pacing.check_rate(2) == 2.0
    for bad in (0, -1, float("inf"), float("nan")):
        with pytest.raises(pacing.PaceError):
            pacing.check_rate(bad)
    with pytest.raises(pacing.PaceError):
        pacing.check_tolerance(-0.1)
    assert pacing.check_tolerance(None) == pacing.TOLERANCE_S


def test_deadlines_are_integer_ns_from_t0():
    assert pacing.period_ns(0.001, 0.5) == 2_000_000 and pacing.period_ns(0.001, 4) == 250_000
    p = pacing.Pace(t0_ns=10_000, period_ns=100, tolerance_ns=5).local(wall_ns=9_000, mono_ns=50)
    assert p.origin_ns == 1_050                       # t0 is 1,000 ns ahead of the wall clock
    assert (p.start(0), p.start(3), p.deadline(3)) == (1_050, 1_350, 1_450)
    assert p.lateness(3, 1_460) == 10 and p.lateness(3, 1_400) == -50


def test_wait_until_sleeps_to_the_instant_and_never_when_behind():
    now = [0]
    slept = []

    def sleep(dt):
        slept.append(dt)
        now[0] += round(dt * 1e9 * 0.6)    # a sleep that wakes early: it loops until there

    assert pacing.wait_until(1_000_000, clock=lambda: now[0], sleep=sleep) > 0 and now[0] >= 1_000_000
    slept.clear()
    assert pacing.wait_until(10, clock=lambda: now[0], sleep=sleep) == 0.0 and not slept


def test_late_ticks_count_past_the_tolerance_and_merge_by_tick():
    p = pacing.Pace(0, 100, tolerance_ns=10, origin_ns=0)
    a, b = pacing.LateTicks(p), pacing.LateTicks(p)
    a.note(0, 105, who=0)         # 5 ns late: within the tolerance
    a.note(1, 230, who=0)         # 30 late
    b.note(1, 250, who=1)         # 50 late: the same tick, finished later by agent 1
    b.note(4, 600, who=1)         # 100 late: the worst tick
    assert (a.count, b.count) == (1, 2)
    s = pacing.summarise({"rate": 1.0, "period_s": 1e-7, "tolerance_s": 1e-8}, [a.counters(), b.counters()], 10)
    assert s["late_ticks"] == 2 and s["worst_tick"] == 4 and s["critical_agent"] == 1
    assert s["max_late_s"] == pytest.approx(100e-9) and s["mean_late_s"] == pytest.approx(75e-9)
    assert s["last_by_agent"] == {"1": 2} and s["worst"][0] == [4, 100e-9, 1]
    assert "2 of 10 ticks late" in pacing.describe(s) and "critical agent 1" in pacing.describe(s)
    none = pacing.summarise({"rate": 1.0, "period_s": 1e-3, "tolerance_s": 1e-3}, [a.counters()][:0], 10)
    assert none["late_ticks"] == 0 and none["critical_agent"] is None
    assert "no late tick of 10" in pacing.describe(none)


def test_the_grant_carries_the_pace_only_when_paced():
    cod = codec.Codec("r1", codec.insecure_secret("r1"))
    plain = codec.Grant("r1", 0, ())
    assert codec.encode_body(plain) == codec.encode_body(codec.Grant("r1", 0, (), None))
    paced = codec.Grant("r1", 0, (), (1_797_000_000_000_000_000, 2_000_000, 1_000_000))
    assert cod.decode(cod.encode(paced)) == paced and cod.decode(cod.encode(plain)) == plain


# ----------------------------------------------------------------------------- paced runs

@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    return load_manifest_and_result(short_sim_run(tmp_path_factory, "pacing-sim", SIM_S))[1]


@pytest.mark.zenoh
@pytest.mark.parametrize("sync", ["coordinator", "neighbours"])
def test_a_paced_run_follows_the_rate_and_equals_sim(sync, sim_run, tmp_path):
    out = tmp_path / "run"
    r = runner.invoke(app, ["run", str(PAPER), "--set", f"time.duration={SIM_S}", "--no-figures", "--out", str(out),
                            "--sync", sync, "--pace", str(SLOW_RATE)])
    assert r.exit_code == 0, r.output
    assert f"pace {SLOW_RATE:g}x" in r.output         # the late-tick line, late ticks or none
    manifest, res = load_manifest_and_result(out)
    assert_same_run(res, sim_run)                    # pacing only waits: the same numbers
    p = json.loads((out / "traffic.json").read_text())["pacing"]
    assert p["rate"] == SLOW_RATE and p["ticks"] == 300 and p["period_s"] == pytest.approx(0.002)
    assert p["measured_by"] == ("coordinator" if sync == "coordinator" else "agents")
    assert 0 <= p["late_ticks"] <= 300 and manifest["complete"] is True
    show = runner.invoke(app, ["show", str(out)])
    assert show.exit_code == 0 and f"pace {SLOW_RATE:g}x" in show.output, show.output


@pytest.mark.zenoh
@pytest.mark.parametrize("sync", ["coordinator", "neighbours"])
def test_paced_wall_time_follows_the_rate(sync):
    """The API's own tick time: at R = 0.5, 300 ticks of 1 ms take at least 0.598 s (the
    waits), and, generously, not ten times that plus the lateness the run itself reports."""
    from zenform.agents.scenario import load_scenario

    sc = load_scenario(PAPER, [f"time.duration={SIM_S}"])
    run = run_distributed(sc, clock=ClockOptions(sync, pacing=Pacing(rate=SLOW_RATE)), output=Output(figures=False))
    p, ticks_s = run.traffic["pacing"], run.timing["ticks_s"]
    assert ticks_s >= 299 * 0.002, ticks_s
    # ends by its last deadline plus the lead and its own largest lateness (+1 s of slack for
    # the end of the run on a shared 2-core machine)
    assert ticks_s <= SIM_S / SLOW_RATE + pacing.LEAD_S + p["max_late_s"] + 1.0, (ticks_s, p)


@pytest.mark.zenoh
@pytest.mark.parametrize("sync", ["coordinator", "neighbours"])
def test_a_slowed_agent_makes_its_tick_late_and_is_named(sync):
    """Follower ``slow.SLOW`` sleeps ``slow.SLOW_S`` = 0.15 s in tick ``slow.SLOW_TICK`` of 30
    ticks of 10 ms at R = 1: that tick ends ~0.14 s late, finished last by that agent, and no
    tick before it is among the latest (the ticks after it carry its lateness while the clock
    catches up, and on a slow machine one of them can end later still); the maths is
    DummyAgent's, so the run equals an unpaced DummyAgent run."""
    sc = ring(4, 30)
    plain = run_distributed(sc, agent_factory=DummyAgent, clock=ClockOptions(sync), output=Output(figures=False))
    run = run_distributed(sc, agent_factory=slow.SlowAgent, clock=ClockOptions(sync, pacing=Pacing(rate=1.0)),
                          output=Output(figures=False))
    p = run.traffic["pacing"]
    assert p["late_ticks"] >= 1, p
    listed = {k: who for k, _late, who in p["worst"]}
    assert p["worst_tick"] >= slow.SLOW_TICK and min(listed) >= slow.SLOW_TICK, p
    assert listed.get(slow.SLOW_TICK, slow.SLOW) == slow.SLOW, p
    if p["worst_tick"] == slow.SLOW_TICK:
        assert p["critical_agent"] == slow.SLOW, p
    # 0.15 s asleep in a 10 ms tick: at least 0.1 s late (well under the 0.14 s expected)
    assert p["max_late_s"] >= 0.1, p
    assert run.timing["ticks_s"] >= 29 * 0.01     # late ticks catch up: the clock waits only when ahead
    for i in range(sc.n_followers):
        assert np.array_equal(run.histories[i]["x"], plain.histories[i]["x"], equal_nan=True)
        assert run.trigger_ticks[i] == plain.trigger_ticks[i]


def test_the_cli_refuses_a_bad_pace(tmp_path):
    for args in (["--pace", "0"], ["--pace", "-1"], ["--pace", "inf"], ["--pace-tolerance", "0.01"],
                 ["--pace", "1", "--pace-tolerance", "-1"]):
        r = runner.invoke(app, ["run", str(PAPER), "--set", "time.duration=0.01", "--out", str(tmp_path / "x"),
                                *args])
        assert r.exit_code == 2, (args, r.output)
    r = runner.invoke(app, ["coordinator", str(PAPER), "--listen", "tcp/127.0.0.1:0", "--pace", "0"])
    assert r.exit_code == 2 and "--pace" in r.output, r.output


@pytest.mark.zenoh
def test_a_paced_run_on_host_daemons_equals_sim(tmp_path, reaped, router, sim_run):  # noqa: F811 (the fixture)
    """``run --hosts --pace``: the daemons need no option, their agents take the pace from
    the coordinator's Grant(0) (neighbour sync, the default) and measure their own ticks."""
    import subprocess

    from tests.runtime.hosts.test_hosts import run_args, start_hosts

    start_hosts(reaped, router, ["a", "b"])
    r = subprocess.run(run_args(router, tmp_path / "run", ["a", "b"], duration=SIM_S) + ["--pace", str(SLOW_RATE)],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    assert f"pace {SLOW_RATE:g}x" in r.stdout, r.stdout
    manifest, res = load_manifest_and_result(tmp_path / "run")
    assert manifest["complete"] is True and manifest["hosts"] == ["a", "b"]
    assert_same_run(res, sim_run)
    p = json.loads((tmp_path / "run" / "traffic.json").read_text())["pacing"]
    assert p["measured_by"] == "agents" and p["ticks"] == 300 and p["rate"] == SLOW_RATE
