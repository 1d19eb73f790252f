"""What makes the figures fast must not change them: frames built ahead, shared text
caches and the worker's warm-up give the same PNG bytes as drawing from nothing."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

from zenform.agents.scenario import load_scenario
from zenform.runtime.figures import frames as figure_frames
from zenform.runtime.figures import pool as figure_pool
from zenform.runtime.figures import warm as figure_warm
from zenform.runtime.figures.draw import figure_jobs, write_figures
from zenform.runtime.figures.pool import run_here
from zenform.runtime.figures.worker import parse_plan

ROOT = Path(__file__).resolve().parents[3]
PAPER = ROOT / "scenarios" / "paper.toml"


@pytest.fixture(scope="module")
def paper_run():
    from zenform.runtime.engine.reference import run_reference

    scenario = load_scenario(PAPER, ["time.duration=0.5"])
    return scenario, run_reference(scenario)


def _plan(scenario, tol=0.01):
    return scenario.n_followers, scenario.time.duration, scenario.time.tick, tol


def _same_bytes(a: list[Path], b: list[Path]) -> None:
    assert [p.name for p in a] == [p.name for p in b]
    for x, y in zip(a, b):
        assert x.read_bytes() == y.read_bytes(), x.name


def test_figures_drawn_on_frames_built_ahead_are_the_same(paper_run, tmp_path):
    scenario, result = paper_run
    fresh = write_figures(tmp_path / "fresh", scenario, result)
    for step in figure_warm.frame_steps(*_plan(scenario)):
        step()
    assert sum(figure_frames.held().values()) == 5
    framed = [run_here(job) for job in figure_jobs(tmp_path / "framed", scenario, result)]
    assert figure_frames.held() == {}                     # every figure took its frame
    _same_bytes(fresh, framed)


def test_a_frame_of_another_shape_is_not_taken(paper_run, tmp_path):
    scenario, result = paper_run
    figure_frames.put(("series", 9), "not a frame")     # no figure of the run has nine rows
    try:
        write_figures(tmp_path, scenario, result)
        assert figure_frames.held() == {("series", 9): 1}
    finally:
        assert figure_frames.take(("series", 9)) == "not a frame"
    assert figure_frames.take(("series", 9)) is None


def _forked(pid: int, timeout: float = 120.0) -> bool:
    """Wait until the worker forked its drawing loops (it does once warmed up, when no job
    came first); False where /proc does not list children."""
    children = Path(f"/proc/{pid}/task/{pid}/children")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if children.read_text().split():
                return True
        except OSError:
            return False
        time.sleep(0.05)
    return False


def test_a_warmed_up_worker_draws_the_same_figures(paper_run, tmp_path):
    """Warmed up to the end (made-up figures, frames), then forked: every figure drawn
    there (none left to this process, as a garbled font once made them), the same bytes."""
    scenario, result = paper_run
    here = write_figures(tmp_path / "here", scenario, result)
    figure_pool.prewarm(workers=2, plan=_plan(scenario))
    procs = list(figure_pool._workers)
    _forked(procs[0].proc.pid)
    jobs = figure_jobs(tmp_path / "there", scenario, result)
    batch = figure_pool.submit(jobs)
    batch.join()
    assert all(path is not None for path in batch.results), batch.results
    there = figure_pool.collect(jobs, batch)
    assert all(p.poll() is not None for p in procs)      # the workers ended
    _same_bytes(here, there)


def test_the_warm_up_draws_every_kind_of_figure():
    from zenform.runtime.figures.warm import steps

    calls = steps(3, 2.0, 0.001, 0.01)
    assert len(calls) == 5
    for call in calls:
        assert str(call()) == "/dev/null"


def test_the_plan_goes_through_the_command_line():
    assert parse_plan("--warm=4,30.0,0.001,0.01") == (4, 30.0, 0.001, 0.01)


def test_this_matplotlib_lets_the_worker_share_its_text_caches():
    code = ("from zenform.runtime.figures import cache as figure_cache\n"
            "assert figure_cache.share() and figure_cache.share()\n"
            "from zenform.runtime.figures.style import plt\n"
            "fig = plt.figure(); fig.text(0.1, 0.1, '$10^{-2}$ follower 0'); fig.canvas.draw()\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
