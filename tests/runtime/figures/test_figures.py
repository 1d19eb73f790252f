"""The figures of a run: the paper's set, the generic set of a plug-in law, the workers."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from zenform.agents.scenario import load_scenario
from zenform.runtime.figures import pool as figure_pool
from zenform.runtime.figures.draw import PAPER_SERIES, figure_jobs, series_of, spare_core, write_figures

ROOT = Path(__file__).resolve().parents[3]
PAPER = ROOT / "scenarios" / "paper.toml"
PAPER_FIGURES = ["fig2_trajectories.png", "fig3_errors.png", "fig4_disturbance_errors.png", "fig5_control.png",
                 "fig6_triggers.png"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
NICE_CEIL = "zenform.runtime.figures.layout:nice_ceil"     # a job that raises on a bad argument


def assert_pngs(paths, folder: Path, names: list[str]) -> None:
    assert sorted(p.name for p in paths) == sorted(names)
    assert sorted(p.name for p in folder.glob("*.png")) == sorted(names)
    for p in paths:
        data = Path(p).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000, p    # a drawn figure, not an empty canvas


@pytest.fixture(scope="module")
def paper_run():
    from zenform.runtime.engine.reference import run_reference

    scenario = load_scenario(PAPER, ["time.duration=0.5"])
    return scenario, run_reference(scenario)


def test_paper_figures_for_a_short_run(paper_run, tmp_path):
    scenario, result = paper_run
    assert all(name in series_of(result) for name in PAPER_SERIES)
    paths = write_figures(tmp_path / "figures", scenario, result)
    assert_pngs(paths, tmp_path / "figures", PAPER_FIGURES)


def _attributes_only(scenario, seed=1):
    """A result as SimResult was before ``series``: the paper's arrays as attributes."""
    rng = np.random.default_rng(seed)
    k, n = scenario.n_ticks + 1, scenario.n_followers
    t = np.arange(k) * scenario.time.tick
    decay = np.exp(-10 * t)[:, None, None]
    arrays = {name: decay * rng.normal(size=(k, n, 3)) for name in PAPER_SERIES}
    arrays["u"][0] = 2.6e6                                  # the input's spike at t = 0: a symlog axis
    for name in PAPER_SERIES:
        arrays[name][k // 2:, 1] = np.nan                   # follower 1 crashed half-way
    ticks = [np.sort(rng.choice(k - 1, size=(k - 1) // 3, replace=False)) for _ in range(n)]
    return SimpleNamespace(t=t, trigger_ticks=ticks, info={}, **arrays)


def test_paper_figures_from_attributes_without_series(tmp_path):
    scenario = load_scenario(PAPER, ["time.duration=0.3"])
    result = _attributes_only(scenario)
    assert not hasattr(result, "series")
    assert set(series_of(result)) == set(PAPER_SERIES)
    paths = write_figures(tmp_path, scenario, result)
    assert_pngs(paths, tmp_path, PAPER_FIGURES)


def test_generic_figures_for_a_law_without_the_papers_series(tmp_path):
    scenario = load_scenario(PAPER, ["time.duration=0.4"])
    k, n = scenario.n_ticks + 1, scenario.n_followers
    t = np.arange(k) * scenario.time.tick
    rng = np.random.default_rng(2)
    series = {
        "q": np.cumsum(rng.normal(size=(k, n, 2)), axis=0),      # two components: two rows
        "gain": rng.normal(size=(k, n)),                          # a scalar per follower
        "state_big": rng.normal(size=(k, n, 2, 4)),               # eight components: drawn as a norm
        "error": np.exp(-20 * t)[:, None, None] * np.ones((1, n, 3)),
        "label": np.zeros((k, n), dtype=bool),                    # not a number to draw: skipped
    }
    result = SimpleNamespace(t=t, series=series, trigger_ticks=[np.arange(0, k - 1, 3 + i) for i in range(n)],
                             info={"units": {"q": "rad"}})
    paths = write_figures(tmp_path, scenario, result)
    assert_pngs(paths, tmp_path, ["series_q.png", "series_gain.png", "series_state_big.png", "series_error.png",
                                  "fig6_triggers.png"])


def test_workers_draw_the_same_figures_and_end(paper_run, tmp_path):
    scenario, result = paper_run
    here = write_figures(tmp_path / "here", scenario, result)
    figure_pool.prewarm(workers=2)
    procs = list(figure_pool._workers)
    assert len(procs) == 2 and len({p.proc.pid for p in procs}) == 1   # two loops, one import of matplotlib
    there = write_figures(tmp_path / "there", scenario, result)
    assert not figure_pool.started()                       # the workers were used up and ended
    assert all(p.poll() is not None for p in procs)
    assert [p.name for p in here] == [p.name for p in there]
    for a, b in zip(here, there):                           # same arrays, same matplotlib: same bytes
        assert a.read_bytes() == b.read_bytes(), a.name


def test_a_job_that_fails_in_a_worker_raises_here():
    figure_pool.prewarm(workers=1)
    try:
        with pytest.raises(ValueError, match="positive finite"):
            figure_pool.run_jobs([(NICE_CEIL, (2.0,)), (NICE_CEIL, (-1.0,))])
        assert figure_pool.run_jobs([(NICE_CEIL, (2.0,))]) == [2.0]   # no workers left: drawn here
    finally:
        figure_pool.shutdown()


def test_unused_workers_are_ended_by_shutdown():
    figure_pool.prewarm(workers=1)
    procs = list(figure_pool._workers)
    figure_pool.shutdown()
    assert not figure_pool.started() and all(p.poll() is not None for p in procs)


def test_jobs_name_figure_functions_of_plain_arrays(paper_run, tmp_path):
    import pickle

    scenario, result = paper_run
    jobs = figure_jobs(tmp_path, scenario, result)
    assert len(jobs) == 5
    for name, args in jobs:                                 # what the workers receive
        assert name.startswith("zenform.runtime.figures.") and callable(figure_pool.resolve(name))
        assert pickle.loads(pickle.dumps((name, args)))[0] == name


def test_drawing_by_workers_keeps_matplotlib_out_of_this_process(tmp_path):
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "from zenform.agents.scenario import load_scenario\n"
            "from zenform.runtime.figures import draw as figures\n"
            "sys.path.insert(0, sys.argv[1])\n"
            "from tests.runtime.figures.test_figures import _attributes_only\n"
            "sc = load_scenario(sys.argv[2], ['time.duration=0.2'])\n"
            "from zenform.runtime.figures import pool as figure_pool\n"
            "figure_pool.prewarm()\n"
            "figures.write_figures(sys.argv[3], sc, _attributes_only(sc))\n"
            "print('matplotlib' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code, str(ROOT), str(PAPER), str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
    assert len(list(tmp_path.glob("*.png"))) == 5


def test_workers_only_when_a_core_is_idle():
    assert spare_core(0.2, 2) and spare_core(1.0, 2) and spare_core(None, 2)
    assert not spare_core(1.5, 2) and not spare_core(4.0, 2) and not spare_core(0.1, 1)


def test_the_load_is_the_lesser_of_the_average_and_the_run_queue(monkeypatch):
    """A machine idle now after a busy minute (a command right after another) has a spare
    core; one busy now and for the last minute has none."""
    from zenform.runtime.figures import draw as figures

    monkeypatch.setattr(figures.os, "getloadavg", lambda: (3.0, 2.0, 1.0))
    monkeypatch.setattr(figures, "_running_now", lambda: 0.0)
    assert figures._load_average() == 0.0
    monkeypatch.setattr(figures, "_running_now", lambda: 5.0)
    assert figures._load_average() == 3.0
    monkeypatch.setattr(figures, "_running_now", lambda: None)
    assert figures._load_average() == 3.0


def test_the_run_queue_counts_the_others(monkeypatch, tmp_path):
    from zenform.runtime.figures import draw as figures

    runs = iter(["0.1 0.1 0.1 3/100 1\n", "0.1 0.1 0.1 1/100 1\n", "0.1 0.1 0.1 2/100 1\n",
                 "0.1 0.1 0.1 2/100 1\n", "0.1 0.1 0.1 9/100 1\n"])
    real_open = open

    def fake_open(path, *a, **k):
        if path == "/proc/loadavg":
            f = tmp_path / "loadavg"
            f.write_text(next(runs))
            return real_open(f, *a, **k)
        return real_open(path, *a, **k)

    monkeypatch.setattr("builtins.open", fake_open)
    monkeypatch.setattr(figures, "RUN_QUEUE_GAP", 0.0)
    assert figures._running_now() == 1.0          # median of 2, 0, 1, 1, 8 (this process not counted)


def test_the_longest_figures_go_to_the_workers_first(paper_run, tmp_path):
    from zenform.runtime.figures.draw import job_cost

    scenario, result = paper_run
    jobs = figure_jobs(tmp_path, scenario, result)
    order = sorted(range(len(jobs)), key=lambda i: -job_cost(jobs[i]))
    assert Path(jobs[order[0]][1][-1]).name == "fig3_errors.png"      # four rows of panels
    assert jobs[order[-1]][0].endswith("fig_trajectories")
