"""The sweep's Parquet table and resuming: one row per key whatever runs twice, a table
pandas reads, the same sweep again runs nothing, new grid values run only the new points, an
interrupted sweep continues, another sweep in the folder is refused; failed rows for points
that raised past ``run_point``; the progress line."""

from __future__ import annotations

import csv

import pandas as pd
import pytest

from tests.conftest import PAPER
from zenform.runtime.results.rundir import RunDirError
from zenform.runtime.studies import store
from zenform.runtime.studies.executors import local_rows
from zenform.runtime.studies.point import PointTask
from zenform.runtime.studies.progress import SweepProgress, clock_text
from zenform.runtime.studies.sweep import FAILED, Grid, run_sweep

SHORT = ("time.duration=0.05",)       # 50 ticks: each point a few milliseconds of engine time


def grid(*vary: str, seeds: int = 1) -> Grid:
    return Grid(str(PAPER), SHORT, vary, seeds)


def row(key: str, keys=("k",), **extra) -> dict:
    base = {c: None for c in store.schema(list(keys)).names}
    return base | {"key": key, "k": "1", "seed": 0, "status": "converged", "error": "", "run_dir": ""} | extra


def test_a_point_written_twice_is_one_row_and_compacting_keeps_it_once(tmp_path):
    store.open_table(tmp_path, {"x": 1})
    store.write_row(tmp_path, row("a", triggers_total=3), ["k"])
    store.write_row(tmp_path, row("a", triggers_total=4), ["k"])      # a worker lost mid-point: run again
    store.write_row(tmp_path, row("b", late_window=[0.1, 0.2]), ["k"])
    assert store.compact(tmp_path, ["k"]) == 2
    store.write_row(tmp_path, row("b", triggers_total=5), ["k"])      # after compacting: the point file wins
    rows = store.read_rows(tmp_path)
    assert sorted(rows) == ["a", "b"] and rows["a"]["triggers_total"] == 4 and rows["b"]["triggers_total"] == 5
    store.compact(tmp_path, ["k"])
    table = pd.read_parquet(tmp_path / store.TABLE)                  # the folder is one table to pandas
    assert sorted(table["key"]) == ["a", "b"] and list(table.loc[table["key"] == "b", "triggers_total"]) == [5]
    assert table.loc[table["key"] == "b", "late_window"].isna().all()
    assert store.read_identity(tmp_path) == {"x": 1}


def test_the_same_sweep_again_runs_nothing_and_new_values_run_only_new_points(tmp_path):
    out = tmp_path / "sw"
    first = run_sweep(grid("trigger.eps_x=0.01,0.05"), out=out, workers=1)
    csv_before = (out / "sweep.csv").read_text()
    seen: list[SweepProgress] = []
    again = run_sweep(grid("trigger.eps_x=0.01,0.05"), out=out, workers=1, progress=seen.append)
    assert again == first and seen == [] and (out / "sweep.csv").read_text() == csv_before
    more = run_sweep(grid("trigger.eps_x=0.01,0.02,0.05"), out=out, workers=1, progress=seen.append)
    assert [r["trigger.eps_x"] for r in more] == ["0.01", "0.02", "0.05"]
    assert {s.before for s in seen} == {2} and seen[-1].done == 3       # one point ran
    assert [more[0], more[2]] == first
    assert len(list(csv.DictReader(open(out / "sweep.csv")))) == 3
    assert len(pd.read_parquet(out / store.TABLE)) == 3


def test_an_interrupted_sweep_keeps_what_finished_and_continues(tmp_path):
    out = tmp_path / "sw"

    def stop_after_two(p):
        if p.done >= 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(grid("trigger.eps_x=0.01,0.02,0.03,0.04", seeds=2), out=out, workers=1, progress=stop_after_two)
    held = store.read_rows(out)
    assert 2 <= len(held) < 8
    seen: list[SweepProgress] = []
    rows = run_sweep(grid("trigger.eps_x=0.01,0.02,0.03,0.04", seeds=2), out=out, workers=1, progress=seen.append)
    assert len(rows) == 8 and seen[0].before == len(held)
    assert all(rows_by_key == held[key] for key, rows_by_key in {r["key"]: r for r in rows}.items() if key in held)


def test_another_sweep_in_the_folder_is_refused_and_names_what_differs(tmp_path):
    out = tmp_path / "sw"
    run_sweep(grid("trigger.eps_x=0.01"), out=out, workers=1)
    with pytest.raises(RunDirError, match="another tol .*--overwrite"):
        run_sweep(grid("trigger.eps_x=0.01"), out=out, workers=1, tol=0.02)
    with pytest.raises(RunDirError, match="another keys"):
        run_sweep(grid("trigger.eps_v=0.01"), out=out, workers=1)
    rows = run_sweep(grid("trigger.eps_v=0.01"), out=out, workers=1, overwrite=True)
    assert list(store.read_rows(out)) == [rows[0]["key"]]


def test_a_point_that_raises_past_run_point_is_a_failed_row(tmp_path):
    task = PointTask("k", str(tmp_path / "missing.toml"), (), {"values": {"a": "1"}, "seed": 0}, 0.01)
    rows = [r for r, _ in local_rows([task], 1) if r is not None]
    assert len(rows) == 1 and rows[0]["status"] == FAILED and rows[0]["key"] == "k"
    assert "missing.toml" in rows[0]["error"]


def test_the_progress_line_gives_counts_rate_and_eta():
    p = SweepProgress(total=40, done=12, before=4, failed=1, running=2, elapsed_s=60.0,
                      dashboard="http://127.0.0.1:8787/status")
    assert p.points_per_min == 8.0 and p.eta_s == 60.0 * 28 / 8
    assert p.text() == ("12/40 done (4 before), 2 running, 1 failed, 8.0 points/min, ETA 3:30, "
                        "dashboard http://127.0.0.1:8787/status")
    assert SweepProgress(total=3).eta_s is None and clock_text(3723) == "1:02:03"
