"""The runtime benchmark's --smoke mode runs in seconds and reports where a tick goes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.zenoh
ROOT = Path(__file__).resolve().parents[2]


def test_bench_smoke(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("bench_runtime", ROOT / "bench" / "bench_runtime.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = bench.main(["--smoke", "--json", str(tmp_path / "runtime.json")])
    (row,) = out["rows"]
    assert row["n"] == 2 and row["median_ticks_per_s"] > 0
    for key in ("wait_us", "compute_us", "send_us", "coord_wait_us"):
        assert row["median_run"][key] >= 0
    assert (tmp_path / "runtime.json").read_text().startswith("{")
    assert "ticks/s" in capsys.readouterr().out
