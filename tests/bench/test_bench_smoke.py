"""The runtime benchmark's --smoke mode runs in seconds and reports where a tick goes."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.bench import load_bench

pytestmark = pytest.mark.zenoh
ROOT = Path(__file__).resolve().parents[2]


def test_bench_smoke(tmp_path, capsys):
    bench = load_bench("bench_runtime.py", "bench_runtime")
    out = bench.main(["--smoke", "--json", str(tmp_path / "runtime.json")])
    (row,) = out["rows"]
    assert row["n"] == 2 and row["median_ticks_per_s"] > 0
    for key in ("wait_us", "compute_us", "send_us", "coord_wait_us"):
        assert row["median_run"][key] >= 0
    assert (tmp_path / "runtime.json").read_text().startswith("{")
    assert "ticks/s" in capsys.readouterr().out
