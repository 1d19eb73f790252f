"""A failed run's partial record read back: ``zenform.load_run`` of a run directory with
``partial.npz`` and no ``timeseries.npz`` gives the record so far, with each follower's last
tick, rows past it NaN, a follower without a record as NaN; the paper law's formation error
is computed from x as for a complete run."""

from __future__ import annotations

import json

import numpy as np
import pytest

import zenform
from tests.conftest import PAPER
from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.reference import run_reference
from zenform.runtime.results.rundir import PartialRecord, RunDir, RunDirError, partial_summary

DURATION = 0.1          # s: 100 ticks of the paper's scenario, enough rows to cut


@pytest.fixture(scope="module")
def reference():
    sc = load_scenario(PAPER, [f"time.duration={DURATION}"])
    return sc, run_reference(sc)


def _record(result, last: dict[int, int]) -> PartialRecord:
    """What agents hand over: their own series (the paper law's has no ``error``), cut at ``last``."""
    histories = {i: {name: a[:, i].copy() for name, a in result.series.items() if name != "error"} for i in last}
    for i, k in last.items():
        for a in histories[i].values():
            a[k + 1:] = np.nan
    ticks = {i: [t for t in result.trigger_ticks[i].tolist() if t < k] for i, k in last.items()}
    return PartialRecord(histories=histories, trigger_ticks=ticks, last_tick=last)


def test_load_run_reads_the_partial_record(tmp_path, reference):
    sc, result = reference
    last = {0: 10, 1: 40, 2: 70}                 # follower 3's record never came
    run = RunDir(tmp_path / "run", sc, "distributed")
    run.fail(RuntimeError("stopped"))
    run.write_partial(_record(result, last))
    loaded = zenform.load_run(tmp_path / "run")
    assert loaded.partial and not loaded.complete
    assert loaded.last_tick.tolist() == [10, 40, 70, -1]
    assert sorted(loaded.timeseries) == sorted(result.arrays())
    for name in ("x", "v", "error"):
        got, want = loaded.timeseries[name], result.series[name]
        assert got.shape == want.shape
        for i, k in enumerate(loaded.last_tick):
            assert np.array_equal(got[: k + 1, i], want[: k + 1, i]), (name, i)
            assert np.isnan(got[k + 1:, i]).all(), (name, i)
    assert [t.tolist() for t in loaded.result.trigger_ticks[:3]] == [
        [t for t in result.trigger_ticks[i].tolist() if t < last[i]] for i in range(3)]
    assert loaded.result.trigger_ticks[3].size == 0


def test_rows_past_the_last_tick_are_nan_even_if_written(tmp_path, reference):
    sc, result = reference
    record = _record(result, {i: 20 for i in range(4)})
    record.histories[1]["x"][21] = 1.0           # a law that wrote part of the next row, then raised
    run = RunDir(tmp_path / "run", sc, "sim")
    run.write_partial(record)
    assert np.isnan(zenform.load_run(tmp_path / "run").result.x[21:, 1]).all()


def test_the_manifest_says_how_far_it_went(tmp_path, reference):
    sc, result = reference
    run = RunDir(tmp_path / "run", sc, "sim")
    run.write_partial(_record(result, {0: 5, 1: 9}))
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["partial"]["last_tick"] == {"0": 5, "1": 9}
    assert partial_summary(manifest) == f"partial.npz: 2 followers, up to ticks 5-9 of {sc.n_ticks}"
    assert partial_summary({**manifest, "complete": True}) is None


def test_no_record_at_all_is_a_clear_error(tmp_path, reference):
    sc, _ = reference
    run = RunDir(tmp_path / "run", sc, "sim")
    run.fail(RuntimeError("stopped before tick 0"))
    with pytest.raises(RunDirError, match="no timeseries.npz and no partial.npz .*stopped before tick 0"):
        zenform.load_run(tmp_path / "run")
