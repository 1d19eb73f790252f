"""Smoke versions of bench/soak.py (the full soak is 300,000 ticks; see its docstring)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.zenoh
_spec = importlib.util.spec_from_file_location(
    "zenform_soak", Path(__file__).resolve().parents[3] / "bench" / "soak.py")
soak = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(soak)


def test_32_followers_complete():
    out = soak.many(32, 100, dummy=True)
    assert out["followers"] == 32 and out["ticks_per_s"] > 0 and out["rejected"] == {}


def test_memory_is_sampled_and_flat_on_a_short_run():
    out = soak.soak(6000, 0.2, dummy=True)
    assert out["samples"] >= 3 and out["processes"]
    # a short run: loose bound; the 300,000-tick figure (bench/soak.py soak) is in the README
    assert out["max_growth"] < 0.25, out


def test_garbage_flood_does_not_stall_the_clock():
    out = soak.foreign(2000, dummy=True, pause=0.001)
    assert out["rejected_total"] > 0
    # two cores shared by 4 agents, the coordinator and the rogue: the clock keeps going at
    # a bounded fraction of its rate (the full figure is in the README)
    assert out["slowdown"] < 10, out
