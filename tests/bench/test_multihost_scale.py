"""bench/multihost_scale.py's pieces that need no root: where the followers went, the verdict of
``zenform diff``, the fault records compared, a process tree (the run itself needs network
namespaces: run by hand, docs/performance.md)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from tests.bench import load_bench

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    return load_bench("multihost_scale.py", "bench_multihost_scale")


def test_placement_per_host():
    bench = _bench()
    manifest = {"placement": {"h1": [1, 3, 5, 7], "h0": [0, 2, 4, 6]},
                "processes": [{"role": "coordinator"},
                              {"role": "agents", "host": "h0", "indices": [0, 2, 4]},
                              {"role": "agents", "host": "h0", "indices": [6]},
                              {"role": "agent", "host": "h1", "index": 1},
                              {"role": "agents", "host": "h1", "indices": [3, 5, 7]}]}
    got = bench.placement(manifest)
    assert list(got) == ["h0", "h1"]
    assert got["h0"] == {"followers": 4, "first": [0, 2, 4], "last": 6, "processes": 2, "per_process": [1, 3]}
    assert got["h1"]["processes"] == 2 and got["h1"]["per_process"] == [1, 3]


def test_verdict_of_zenform_diff():
    bench = _bench()
    same = subprocess.CompletedProcess([], 0, "A: a\nB: b\n  x  equal  51x4x3\n\nidentical: 8 arrays equal\n", "")
    assert bench.verdict(same) == ["identical: 8 arrays equal"]
    other = subprocess.CompletedProcess([], 1, "  t  equal  51\n  u  DIFFERS  51x4x3  600\n\n"
                                               "different: u; 2 metric(s) differ (bit for bit)\n", "")
    assert bench.verdict(other) == ["different: u; 2 metric(s) differ (bit for bit)", "u  DIFFERS  51x4x3  600"]


def test_fault_records_compared(tmp_path):
    bench = _bench()
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    assert bench.same_faults(a, b) is None                       # neither run had faults
    np.savez(a / "faults.npz", tick=np.arange(4), kind=np.zeros(4, dtype=np.int64))
    assert bench.same_faults(a, b) == "faults.npz only in the distributed run"
    np.savez(b / "faults.npz", tick=np.arange(4), kind=np.zeros(4, dtype=np.int64))
    assert bench.same_faults(a, b) is None
    np.savez(b / "faults.npz", tick=np.arange(4), kind=np.ones(4, dtype=np.int64))
    assert bench.same_faults(a, b) == "faults.npz: kind differs"


def test_process_tree_holds_a_child():
    bench = _bench()
    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    try:
        assert child.pid in bench.tree(os.getpid(), bench._children())
        memory = bench.TreeMemory({"me": os.getpid()})
        memory.sample()
        got = memory.mib()["me"]
        assert got["processes"] >= 2 and got["peak_rss_mib"] > 0
    finally:
        child.communicate(b"", timeout=10)
