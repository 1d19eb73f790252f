"""The lane kernel (agents/lanes.py) gives the runs of ``kernel.group_ticks`` bit for bit,
and is used exactly where it applies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.conftest import PAPER, ROOT
from zenform.agents import lanes, params
from zenform.agents.agent import agent_params
from zenform.agents.errors import DivergenceError
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference

RING8 = ROOT / "scenarios" / "ring8.toml"


def _both(path, sets, monkeypatch):
    """The run through the lanes and through group_ticks (lanes switched off)."""
    sc = load_scenario(path, sets)
    on = run_reference(sc)
    with monkeypatch.context() as m:
        m.setattr(lanes, "applies", lambda fp, ip: False)
        off = run_reference(sc)
    return sc, on, off


def _assert_same(on, off):
    for name in on.series:
        assert np.array_equal(on.series[name], off.series[name], equal_nan=True), name
    assert [list(t) for t in on.trigger_ticks] == [list(t) for t in off.trigger_ticks]


@pytest.mark.parametrize("path, sets", [
    (PAPER, ["time.duration=0.4"]),
    (PAPER, ["time.duration=0.3", "controller.law=finite_time"]),
    (PAPER, ["time.duration=0.2", "controller.observer=finite_time", "trigger.eps_x=0.002"]),
    # 24 followers: 72 lanes, two blocks of LANES
    (RING8, ["time.duration=0.05", "graph.n=24", "graph.k=2", "graph.leader=[0, 12]"]),
])
def test_lanes_equal_group_ticks(path, sets, monkeypatch):
    sc, on, off = _both(path, sets, monkeypatch)
    assert lanes.applies(*_packed(sc))
    assert sum(len(t) for t in on.trigger_ticks) > 0
    _assert_same(on, off)


def test_a_diverging_run_stops_at_the_same_follower_and_tick(monkeypatch):
    sc = load_scenario(PAPER, ["time.duration=0.2", "followers.position_scale=3"])
    with pytest.raises(DivergenceError) as lane_err:
        run_reference(sc)
    monkeypatch.setattr(lanes, "applies", lambda fp, ip: False)
    with pytest.raises(DivergenceError) as group_err:
        run_reference(sc)
    assert str(lane_err.value) == str(group_err.value)


def _packed(sc):
    packed = [params.pack(agent_params(sc, i)) for i in range(sc.n_followers)]
    return np.stack([p[0] for p in packed]), np.stack([p[1] for p in packed])


@pytest.mark.parametrize("sets, expected", [
    ([], True),
    (["controller.law=finite_time"], True),
    (["time.integrator=rk4"], False),
    (["time.adaptive=true"], False),
    (["controller.sign=tanh"], False),
    (["controller.p=0.5"], False),
    (["controller.q=2.0"], False),
])
def test_applies_only_to_the_case_it_covers(sets, expected):
    assert lanes.applies(*_packed(load_scenario(PAPER, sets))) is expected


def test_the_engine_uses_the_lanes_where_they_apply(monkeypatch):
    calls = []
    real = lanes.lane_ticks

    def spy(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(lanes, "lane_ticks", spy)
    run_reference(load_scenario(PAPER, ["time.duration=0.01"]))
    assert calls
    calls.clear()
    run_reference(load_scenario(PAPER, ["time.duration=0.01", "controller.sign=tanh"]))
    assert not calls


_VECTOR_CHECK = """
import numpy as np
from zenform.agents import lanes
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
run_reference(load_scenario(r"{paper}", ["time.duration=0.01"]))
asm = lanes.lane_ticks.inspect_asm(lanes.lane_ticks.signatures[0])
print(asm.count("vdivpd"), asm.count("vdivsd"))
"""


def _has_avx2() -> bool:
    try:
        return " avx2" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


@pytest.mark.skipif(not _has_avx2(), reason="the check reads x86-64 AVX2 instructions")
def test_the_lane_loop_compiles_to_vector_divisions(tmp_path):
    """The closed loop's divisions (13), (15), (18) come out as packed ``vdivpd`` in the lane
    kernel: an edit that leaves a call or an unprovable overlap in the loop makes it scalar
    again, silently (numba shows the machine code only of what it compiled in this process:
    a fresh cache)."""
    import os
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _VECTOR_CHECK.format(paper=PAPER)], check=True,
                         capture_output=True, text=True, timeout=600,
                         env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}).stdout
    packed, scalar = (int(v) for v in out.split()[-2:])
    assert packed >= 3, (packed, scalar)
