"""The reference engine at larger N: the same bits whatever the chunking of the disturbance
draws, the grouped lanes equal to stepping each follower, one follower's (and one link's) stream built alone."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from zenform.agents.agent import NOISE_CHUNK, disturbance_stream, disturbance_streams
from zenform.agents.scenario import scenario_from_dict
from zenform.runtime.engine import reference
from zenform.runtime.network import faults
from zenform.runtime.results.result import SimResult

ROOT = Path(__file__).resolve().parents[3]


def generated(n: int, graph: str, k: int, ticks: int, seed: int = 3):
    """The paper's scenario on a generated graph of ``n`` followers started on a circle."""
    data = tomllib.loads((ROOT / "scenarios" / "paper.toml").read_text())
    data["seed"] = seed
    data["compare_with_paper"] = False
    data["time"]["duration"] = ticks * data["time"]["tick"]
    data["graph"] = {"type": graph, "n": n, "k": k, "leader": [0]}
    data["formation"].pop("phases_deg")
    data["followers"] = {key: v for key, v in data["followers"].items() if key not in ("positions", "velocities")}
    data["followers"]["layout"] = "circle"
    return scenario_from_dict(data, f"{graph}{n}")


def assert_same(a: SimResult, b: SimResult) -> None:
    assert list(a.series) == list(b.series)
    for name in a.series:
        assert np.array_equal(a.series[name], b.series[name], equal_nan=True), name
    assert len(a.trigger_ticks) == len(b.trigger_ticks)
    for ka, kb in zip(a.trigger_ticks, b.trigger_ticks, strict=True):
        assert np.array_equal(ka, kb)


def test_one_stream_is_the_spawned_child():
    sc = generated(70, "ring", 1, 2)
    streams = disturbance_streams(sc)
    for i in (0, 1, 37, 69):
        assert np.array_equal(disturbance_stream(sc, i).standard_normal(500), streams[i].standard_normal(500))
    one, two = (disturbance_stream(sc, i).standard_normal(5) for i in (1, 2))
    assert not np.array_equal(one, two)


def test_one_link_stream_is_the_spawned_child():
    sc = generated(9, "ring", 1, 2, seed=5)
    children = np.random.SeedSequence([5, faults.FAULT_TAG]).spawn(81)
    for sender, receiver in ((0, 1), (8, 7), (4, 3)):
        want = np.random.default_rng(children[sender * 9 + receiver]).random(200)
        assert np.array_equal(faults.link_rng(sc, sender, receiver).random(200), want)


@pytest.mark.parametrize(("n", "substeps", "ticks"), [(4, 100, 30_000), (1024, 100, 100), (1024, 100, 10**6),
                                                     (4096, 1000, 50), (3, 100, 7)])
def test_noise_chunk_is_bounded(n, substeps, ticks):
    chunk = reference.noise_chunk(n, substeps, ticks)
    assert 1 <= chunk <= min(NOISE_CHUNK, ticks)
    assert chunk == 1 or n * chunk * substeps * 3 * 8 <= reference.NOISE_BYTES


def test_chunking_keeps_the_bits(monkeypatch):
    """Chunks of 512 ticks, and of 3 ticks with a shorter last chunk (many compiled calls,
    the draws double-buffered across them): the same run."""
    sc = generated(40, "ring", 1, 31)
    whole = reference.run_reference(sc)
    per_tick = 40 * sc.time.substeps * 3 * 8
    monkeypatch.setattr(reference, "NOISE_BYTES", 3 * per_tick)
    assert reference.noise_chunk(40, sc.time.substeps, sc.n_ticks) == 3
    assert_same(whole, reference.run_reference(sc))


def test_lanes_over_blocks_equal_stepping_each_follower():
    """48 followers on k_nearest k = 3 (144 lanes: three blocks, neighbours in other
    blocks): the grouped engine equals ``FollowerAgent.step`` one follower at a time."""
    sc = generated(48, "k_nearest", 3, 25)
    grouped = reference.run_reference(sc)
    agents = reference.build_agents(sc)
    ticks = reference._run_stepwise(sc, agents, None)
    stepped = SimResult.from_histories(sc, [a.history() for a in agents], ticks)
    assert sum(len(k) for k in grouped.trigger_ticks) > 48      # some followers broadcast after tick 0
    assert_same(grouped, stepped)
