"""bench/bench_all.py runs in its smoke mode (no timing assertions); HELICS only where it is
installed (``pip install -e ".[bench]"``), skipped cleanly otherwise."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from tests.bench import load_bench

ROOT = Path(__file__).resolve().parents[2]
PEERS = ROOT / "bench" / "peers"


def _helics_available() -> bool:
    try:
        import helics  # noqa: F401
        return True
    except Exception:
        return False


def test_graphs():
    sys.path.insert(0, str(PEERS))
    from _common import adjacency, linked, neighbours
    a4 = adjacency(4)
    assert a4 == [[0, 1, 1, 0], [1, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0]]   # scenarios/paper.toml
    a8 = adjacency(8)
    assert all(neighbours(a8, i) == tuple(sorted({(i - 1) % 8, (i + 1) % 8})) for i in range(8))
    assert linked(a4, 2) == (0,)


@pytest.mark.zenoh
def test_bench_all_smoke(tmp_path, capsys):
    bench = load_bench("bench_all.py", "bench_all")
    out_json = tmp_path / "all.json"
    argv = ["--smoke", "--json", str(out_json)]
    if not _helics_available():
        argv += ["--skip", "helics"]
    out = bench.main(argv)
    assert out["smoke"] and out["sizes"] == [2]
    for part in ("zenform", "barrier") + (("helics",) if _helics_available() else ()):
        rows = out[part]["rows"]
        assert rows and all(r["median"] and r["median"] > 0 for r in rows), (part, rows)
        assert "2" in out[part]["best"]
    assert {r["mode"] for r in out["barrier"]["rows"]} == {"peer", "client"}
    # zenform in both modes, one process per follower and scale mode (2 per process)
    assert {(r["mode"], r["agents_per_process"], r["sync"]) for r in out["zenform"]["rows"]} == \
        {(m, k, s) for m in ("peer", "client") for k in (1, 2) for s in ("coordinator", "neighbours")}
    assert set(out["ratios"]["zenform_over_barrier_same_mode"]) == {"2/peer", "2/client"}
    if _helics_available():
        assert {r["core"] for r in out["helics"]["rows"]} == {"zmq", "ipc", "tcp"}
        assert out["ratios"]["zenform_over_helics"]["2"] > 0
    assert out["ratios"]["zenform_over_barrier"]["2"] > 0
    e = out["engine"]
    assert e["compiled_substeps_per_s"] > 0 and e["numpy_substeps_per_s"] > 0
    t = out["traffic"]
    assert t["app_bytes_per_state_message"] > 0 and t["sync_messages_per_tick"] > 0
    assert 0 < t["event_to_periodic_ratio"] <= 1
    assert json.loads(out_json.read_text())["table"] == out["table"]
    text = capsys.readouterr().out
    assert "bare Zenoh barrier" in text and "zenform / bare barrier" in text


@pytest.mark.zenoh
def test_barrier_wait_is_bounded():
    """A barrier whose agents cannot finish in time fails within its deadline, children reaped."""
    import time
    barrier = load_bench("peers/zenoh_barrier.py", "zenoh_barrier")
    t0 = time.monotonic()
    with pytest.raises((TimeoutError, RuntimeError)):
        barrier.run_once(2, 10_000_000, "peer", timeout=4.0)
    assert time.monotonic() - t0 < 15.0


@pytest.mark.skipif(not _helics_available(), reason="helics not installed (pip install -e '.[bench]')")
def test_helics_one_core():
    helics = load_bench("peers/helics_lockstep.py", "helics_lockstep")
    r = helics.run_once(2, 50, "ipc", timeout=40.0)
    assert r["ticks_per_s"] > 0


@pytest.mark.zenoh
def test_profile_tick_reports_the_cpu_split(capsys):
    """bench/profile_tick.py: one small run, the CPU of every agent's threads accounted."""
    prof = load_bench("profile_tick.py", "profile_tick")
    r = prof.main(["--agent", "dummy", "--n", "2", "--ticks", "200", "--per-process", "2"])
    assert r["ticks_per_s"] > 0 and r["per_process"] == 2
    if sys.platform.startswith("linux"):
        assert r["cpu_main_per_agent_us"] > 0 and r["cpu_other_per_agent_us"] >= 0
        assert r["cpu_per_tick_us"] > 0 and r["cpu_budget_per_tick_us"] > 0
    assert "agent CPU per tick" in capsys.readouterr().out
