"""Fault injection and the Section 6 extensions in the in-process engine (runtime/network/faults.py,
agents/predictor.py); the distributed runtime's equality is in tests/runtime/network/test_faults_distributed.py."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from zenform.agents.errors import ScenarioError
from zenform.agents.predictor import compensated_thresholds, predict
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.network import faults
from zenform.runtime.results.rundir import load_fault_events
from zenform.runtime.studies.sweep import Grid, late_error, run_sweep

ROOT = Path(__file__).resolve().parents[3]
PAPER = ROOT / "scenarios" / "paper.toml"


def paper(*sets):
    return load_scenario(PAPER, list(sets))


# ----------------------------------------------------------------------------- scenario keys

def test_fault_keys_validate_all_at_once():
    with pytest.raises(ScenarioError) as exc:
        paper("time.duration=0.1", "faults.loss=1.2", "faults.lost=0.1", "controller.predictor=psychic",
              "faults.links=[{from=0, to=3, loss=0.5}]", "faults.crash=[{agent=9, time=1.0}]",
              "faults.burst={p_good_bad=0.1}", "trigger.loss_compensation=maybe")
    text = str(exc.value)
    for key in ("faults.loss", "faults.lost", "controller.predictor", "faults.links[0]",
                "faults.crash[0].agent", "faults.burst", "trigger.loss_compensation"):
        assert key in text, key


def test_modes_and_plain():
    sc = paper("time.duration=0.1")
    assert sc.plain and sc.predictor == "off" and sc.trigger.loss_compensation == "off"
    sc = paper("time.duration=0.1", "controller.predictor=true", "trigger.loss_compensation=true",
               "faults.loss=0.2", "faults.links=[{from=1, to=0, loss=0.5}]",
               "faults.partitions=[{groups=[[0,1],[2,3]], start=0.02, end=0.05}]")
    assert sc.predictor == "age" and sc.trigger.loss_compensation == "linear" and not sc.plain
    assert sc.faults.link(1, 0).loss == 0.5 and sc.faults.link(0, 1).loss == 0.2
    # the partition cuts every link between the groups, both ways: 2 * 2 * 2 directed pairs
    assert len(sc.faults.outages) == 8


# ----------------------------------------------------------------------------- decisions

def test_bernoulli_loss_fraction_is_near_loss():
    sc = paper("time.duration=0.1", "faults.loss=0.2")
    ch = faults.LinkChannel(sc, 0, 1)
    n = 20000
    dropped = sum(ch.decide(s, s)[0] == faults.LOSS for s in range(1, n + 1))
    # binomial sd sqrt(p(1-p)/n) = 0.0028: 4 sd
    assert abs(dropped / n - 0.2) < 4 * math.sqrt(0.2 * 0.8 / n)
    # seeded: the same link and seed decide the same, another link differently
    def kinds(j, i):
        ch = faults.LinkChannel(sc, j, i)
        return [ch.decide(s, s)[0] for s in range(1, 200)]

    a, b, c = kinds(0, 1), kinds(0, 1), kinds(1, 0)
    assert a == b and a != c


def test_gilbert_elliott_stationary_loss_and_bursts():
    sc = paper("time.duration=0.1", "faults.burst={p_good_bad=0.05, p_bad_good=0.2, loss_bad=0.9}")
    assert sc.faults.default.nominal_loss == pytest.approx(0.2 * 0.9)
    ch = faults.LinkChannel(sc, 0, 1)
    n = 50000
    drops = np.array([ch.decide(s, s)[0] == faults.LOSS for s in range(1, n + 1)])
    # pi_B loss_bad = 0.18; bursts (mean length 5) inflate the sd about 3-fold over binomial
    assert abs(drops.mean() - 0.18) < 0.02
    # bursty: a drop is followed by a drop far more often than the mean rate
    assert drops[1:][drops[:-1]].mean() > 0.5


def test_fixed_delay_lands_in_its_tick():
    sc = paper("time.duration=0.1", "faults.delay_ticks=3")
    box = faults.DelayLine(sc, 0, (1, 2), np.zeros((2, 6)), predictor=True)
    vec = np.arange(6.0) + 1
    box.offer(1, 1, 10, vec)           # broadcast at the end of tick 10: normally held in tick 11
    for k in (11, 12, 13):
        assert np.all(box.held(k)[0] == 0), k
    assert np.array_equal(box.held(14)[0], vec)     # 11 + 3
    assert box.delayed == 1 and box.events[0][0] == faults.DELAY and box.events[0][5] == 14


def test_random_delay_and_reordering_keeps_the_newest():
    sc = paper("time.duration=0.1", "faults.tau_max=0.0105")   # up to ceil(10.5) = 11 ticks
    box = faults.DelayLine(sc, 0, (1, 2), np.zeros((2, 6)), predictor=True)
    for s in range(1, 400):
        box.offer(1, s, s, np.full(6, float(s)))
    delays = [e[5] - e[4] - 1 for e in box.events if e[0] == faults.DELAY]
    assert min(delays) >= 1 and max(delays) == 11
    for k in range(2, 420):
        held = box.held(k)[0, 0]
        # what is held is the newest delivered: sent by k-1 at the latest, never older than before
        assert held <= k - 1
        assert held >= getattr(box, "_prev", 0.0)
        box._prev = held
    assert any(e[0] == faults.SUPERSEDED for e in box.events)   # overtaken messages dropped


def test_outage_window_drops_by_send_time():
    sc = paper("time.duration=0.1", "faults.outages=[{from=1, to=0, start=0.010, end=0.020}]")
    ch = faults.LinkChannel(sc, 1, 0)
    kinds = [ch.decide(s, k)[0] for s, k in enumerate(range(0, 30), 1)]
    # broadcast instant (k + 1) tick in [0.010, 0.020): ticks 9..18
    assert [k for k, kind in enumerate(kinds) if kind == faults.OUTAGE] == list(range(9, 19))


# ----------------------------------------------------------------------------- the engine

def test_engine_replay_and_totals():
    sc = paper("time.duration=0.3", "faults.loss=0.3", "faults.tau_max=0.004")
    r = run_reference(sc)
    assert np.array_equal(faults.replay(sc, r.trigger_ticks), r.fault_events)
    f = r.info["faults"]
    sent_links = sum(len(r.trigger_ticks[j]) * int((sc.adjacency[:, j] > 0).sum()) for j in range(4))
    # the fraction of all link deliveries that were dropped, near loss (a few hundred messages)
    assert abs(f["state_messages_dropped"] / sent_links - 0.3) < 0.06
    assert f["state_messages_delayed"] > 0


def test_crashed_agent_neighbours_hold_its_last_broadcast():
    sc = paper("time.duration=0.4", "faults.crash=[{agent=2, time=0.1}]")
    r = run_reference(sc)
    assert np.all(r.trigger_ticks[2] < 100)
    assert np.isfinite(r.x[:101, 2]).all() and np.isnan(r.x[101:, 2]).all()   # record ends at the crash
    assert np.isfinite(r.x[:, [0, 1, 3]]).all()                                # the run completes
    last = r.trigger_ticks[2][-1] + 1            # sample at the end of the last broadcast tick
    want = np.concatenate([r.x[last, 2], r.v[last, 2]])
    for i in range(4):
        if i != 2 and sc.adjacency[i, 2] > 0:
            row = list(sc.neighbours(i)).index(2)
            assert np.array_equal(r.held_at_end[i][row], want)
    assert r.info["faults"]["crashed"] == [{"agent": 2, "tick": 100, "time": 0.1}]


def test_predictor_without_faults():
    base = run_reference(paper("time.duration=1.2"))
    delay = run_reference(paper("time.duration=1.2", "controller.predictor=delay"))
    # "delay" extrapolates over the delivery delay only: zero without faults, the same run
    assert np.array_equal(base.x, delay.x)
    # (the first ~0.2 s every follower broadcasts every tick: the age is zero there too)
    age = run_reference(paper("time.duration=1.2", "controller.predictor=age"))
    assert not np.array_equal(base.x, age.x)      # a first-order hold between events


def test_predictor_lowers_the_error_under_delay():
    sets = ["time.duration=3.0", "faults.delay_ticks=5"]
    off = late_error(run_reference(paper(*sets)))
    on = late_error(run_reference(paper(*sets, "controller.predictor=delay")))
    # measured 1.04e-3 against 3.5e-4 (seed 0): the predictor removes most of the delay term
    assert on < 0.7 * off


def test_periodic_baseline_and_compensated_thresholds():
    r = run_reference(paper("time.duration=0.1", "trigger.period_ticks=5"))
    for ticks in r.trigger_ticks:
        assert ticks.tolist() == list(range(4, 100, 5))
    assert compensated_thresholds(0.01, 0.02, 0.2, "linear") == pytest.approx((0.008, 0.016))
    assert compensated_thresholds(0.01, 0.01, 0.36, "sqrt") == pytest.approx((0.008, 0.008))
    r = run_reference(paper("time.duration=0.1", "trigger.loss_compensation=silence",
                            "trigger.silence_ticks=7", "trigger.eps_x=1e3", "trigger.eps_v=1e3"))
    assert r.trigger_ticks[0].tolist() == list(range(6, 100, 7))
    assert predict(np.ones(3), np.ones(3), 0.5, 0.2).tolist() == [1.2, 1.2, 1.2]


# ----------------------------------------------------------------------------- record, CLI, sweep

def test_sim_writes_the_fault_record(tmp_path):
    from zenform.cli.main import app

    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["sim", str(PAPER), "--set", "time.duration=0.2", "--set", "faults.loss=0.2",
                                   "--set", "faults.crash=[{agent=3, time=0.15}]", "--out", str(out),
                                   "--no-figures"])
    assert res.exit_code == 0, res.output
    traffic = json.loads((out / "traffic.json").read_text())
    events = load_fault_events(out)
    assert traffic["state_messages_dropped"] == int(np.isin(events[:, 0], faults.DROPS).sum()) > 0
    assert traffic["crashed"][0]["agent"] == 3 and "state_messages_delayed" in traffic
    res = CliRunner().invoke(app, ["check", str(PAPER), "--set", "faults.tau_max=0.01"])
    assert "T_max + tau_max" in res.output and "h - tau_max > 0" in res.output


def test_sweep_files_exist_and_parse(tmp_path):
    rows = run_sweep(Grid(str(PAPER), ("time.duration=0.2",), ("faults.loss=0,0.3", "controller.predictor=false,true"),
                          seeds=1), out=tmp_path, workers=1)
    assert len(rows) == 4 and not any(r["error"] for r in rows)
    with open(tmp_path / "sweep.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4 and {"faults.loss", "mean_abs_error_late", "state_messages_dropped"} <= set(table[0])
    assert json.loads((tmp_path / "sweep.json").read_text())["engine"] == "reference"
    assert (tmp_path / "sweep.md").read_text().count("\n") == 2 + 4
    assert (tmp_path / "sweep.png").stat().st_size > 0
