"""bench/scale.py --diff: the distributed run against the in-process engine, bit for bit; its
comparison names the first difference, and its smoke run (12 followers, both clocks, loss
and delay) is equal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.bench import load_bench

ROOT = Path(__file__).resolve().parents[2]


def _scale():
    return load_bench("scale.py", "bench_scale")


class EngineRun:
    """What ``compare`` reads of a ``DistributedRun``, made of an engine's result."""

    def __init__(self, scale, sc, result):
        self.result, self.fault_events = result, result.fault_events
        self.traffic = scale.periodic_baseline(sc, result.trigger_ticks)

    def sim_result(self, scenario):
        return self.result


def test_parse_faults():
    scale = _scale()
    assert scale.parse_faults("loss=0.2,delay=2") == {"loss": 0.2, "delay_ticks": 2}
    assert scale.parse_faults("") == {}
    for bad in ("loss", "loss=", "loss=much"):
        with pytest.raises(Exception, match="--faults"):
            scale.parse_faults(bad)


def test_compare_names_the_first_difference():
    scale = _scale()
    sc = scale.build(6, "ring", 0.03, faults={"loss": 0.2, "delay_ticks": 2})
    ref = scale.run_reference(sc)
    assert scale.compare(sc, EngineRun(scale, sc, scale.run_reference(sc)), ref)["equal"]

    other = scale.run_reference(sc)
    other.series["u"][10, 2, 0] = np.nextafter(other.series["u"][10, 2, 0], np.inf)   # one ulp
    got = scale.compare(sc, EngineRun(scale, sc, other), ref)
    assert not got["equal"] and got["first"].startswith("u from tick 10: 1 entries")

    other = scale.run_reference(sc)
    other.trigger_ticks[3] = other.trigger_ticks[3][:-1]
    got = scale.compare(sc, EngineRun(scale, sc, other), ref)
    assert got["first"].startswith(f"triggers: follower 3, #{len(ref.trigger_ticks[3]) - 1}: tick none distributed")

    run = EngineRun(scale, sc, scale.run_reference(sc))
    run.traffic = dict(run.traffic, state_messages_sent=run.traffic["state_messages_sent"] + 1)
    assert scale.compare(sc, run, ref)["first"].startswith("state_messages_sent: ")

    run = EngineRun(scale, sc, scale.run_reference(sc))
    run.fault_events = run.fault_events[:-1]
    assert scale.compare(sc, run, ref)["first"].startswith("fault events: ")


@pytest.mark.zenoh
def test_smoke_diff_both_clocks_with_faults_is_equal(capsys):
    scale = _scale()
    assert scale.main(["--smoke", "--diff", "--skip-engine", "--sync", "both", "--faults", "loss=0.2,delay=2"]) == 0
    rows = capsys.readouterr().out.splitlines()[1:]
    assert len(rows) == 2 and all(r.endswith(" yes") for r in rows), rows
    assert [r.split()[-2] for r in rows] == ["coordinator", "neighbours"]
