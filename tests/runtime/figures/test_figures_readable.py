"""What keeps the figures readable: dense series as envelopes, each follower's own spread,
intervals and rates binned for the law's pace, legends that fit, Figure 7 per law."""

from types import SimpleNamespace

import numpy as np
import pytest

from zenform.agents.contract import law_title, law_units
from zenform.agents.scenario import load_scenario
from zenform.runtime.figures.layout import (
    MAX_INTERVAL_BARS,
    follower_ranges,
    interval_bins,
    is_dense,
    rate_bin_ticks,
)
from zenform.runtime.results.metrics import Presentation, presentation
from zenform.runtime.studies.paper_table import ROW_NAMES, row_names

from .test_figures import PAPER, PNG_MAGIC


def test_a_chattering_input_is_dense_and_a_smooth_decay_is_not():
    t = np.linspace(0, 2.5, 2501)
    chatter = np.where(np.arange(2501) % 4 < 2, 10.0, 30.0)[:, None] * np.ones((1, 4))
    decay = np.exp(-3 * t)[:, None] * np.ones((1, 4))
    assert is_dense(chatter, 300)
    assert not is_dense(decay, 300)
    # noise a hundredth of the panel's height (the settled error) is not dense either
    rng = np.random.default_rng(0)
    assert not is_dense(decay + 1e-4 * rng.normal(size=decay.shape), 300)


def test_density_is_judged_on_the_axis_scale_and_ignores_nan():
    y = np.zeros((1000, 2))
    y[0] = 1e6                                       # one spike at t = 0 on a symlog axis
    y[1:, 0] = np.where(np.arange(999) % 2, 1.0, -1.0)
    assert not is_dense(y, 300)                      # linear: the flips are 1e-6 of the height
    assert is_dense(y, 300, linthresh=1.0)           # symlog: they are a sixth of it, every sample
    y[:, 1] = np.nan
    assert is_dense(y, 300, linthresh=1.0)


def test_each_follower_has_its_own_range():
    y = np.stack([np.linspace(0, 1, 101), np.linspace(-2, 0, 101), np.full(101, np.nan)], axis=1)
    r = follower_ranges(y)
    np.testing.assert_allclose(r.lo[:2], [0, -2])
    np.testing.assert_allclose(r.hi[:2], [1, 0])
    np.testing.assert_allclose(r.inner_lo[:2], [0.05, -1.9])
    np.testing.assert_allclose(r.inner_hi[:2], [0.95, -0.1])
    assert np.isnan(r.lo[2]) and np.isnan(r.inner_hi[2])     # a follower with no sample


def test_intervals_per_tick_for_the_paper_and_logarithmic_for_a_slow_law():
    assert interval_bins([np.array([1, 2, 2, 3, 2, 1]), np.array([2, 2, 4])]) is None
    slow = [np.array([5, 40, 38, 41, 300]), np.array([37, 45])]
    edges = interval_bins(slow)
    assert edges is not None and len(edges) > 2
    assert edges[0] <= 5 and edges[-1] >= 300 and np.all(np.diff(np.log(edges)) > 0)
    pooled = np.concatenate(slow)
    counts, _ = np.histogram(pooled, bins=edges)
    assert counts.sum() == len(pooled)               # every interval lands in a bin
    assert MAX_INTERVAL_BARS < 37


def test_rate_bins_widen_for_a_law_that_broadcasts_rarely():
    assert rate_bin_ticks(30.0, 1e-3, 0.002, 150) == 200        # the paper's run: 0.2 s bins
    assert rate_bin_ticks(30.0, 0.01, 0.45, 150) == 250          # 5 broadcasts 0.45 s apart: 2.5 s bins
    assert rate_bin_ticks(30.0, 0.01, None, 150) == 20


def test_legends_wrap_to_the_figure_width():
    from zenform.runtime.figures.style import legend_columns

    short = [f"follower {i}" for i in range(4)]
    assert legend_columns(short, 10.0) == 4
    long = ["convergence, t = 6.420 s (all |error| < 0.01 after)",
            "spread, per follower after the transient: thick 5-95 %, thin min-max",
            "tolerance band, |error| < 0.01"]
    assert legend_columns(long, 10.0) == 2
    assert legend_columns(long, 3.5) == 1


class _Declared:
    units = {"error": "m/s"}
    title = "A law of one's own"


def test_units_and_title_come_from_the_law():
    assert law_units(_Declared) == {"error": "m/s"} and law_title(_Declared) == "A law of one's own"
    assert law_units(object) == {} and law_title(object) is None
    paper = presentation(load_scenario(PAPER, []))
    assert paper.unit("error") == "m" and "Yue et al." in paper.title
    assert Presentation().suffix("error") == "" and Presentation({"error": "m/s"}).suffix("error") == " (m/s)"


def test_metric_names_carry_the_laws_unit_or_none():
    assert row_names("m") == ROW_NAMES
    assert row_names("m/s")["max_abs_error_post"] == "Max abs error after convergence (m/s)"
    assert row_names("")["mean_abs_error_post"] == "Mean abs error after convergence"
    assert row_names("")["convergence_time"] == ROW_NAMES["convergence_time"]


def _result(t, error):
    return SimpleNamespace(t=t, error=error)


def test_figure_7_marks_each_laws_convergence(tmp_path):
    from zenform.runtime.figures.comparison import law_timing
    from zenform.runtime.figures.draw import fig_comparison

    t = np.arange(10001) * 1e-3
    fast = np.exp(-4 * t)[:, None, None] * np.ones((1, 2, 3))
    slow = np.exp(-2 * t)[:, None, None] * np.ones((1, 2, 3))
    runs = {"fast law": _result(t, fast), "slow law": _result(t, slow)}
    conv, split = law_timing(runs, 0.01)
    # |e| < 0.01 from exp(-4 t) < 0.01 on: t > ln(100) / 4, one sample later at most
    assert conv["fast law"] == pytest.approx(np.log(100) / 4, abs=2e-3)
    assert conv["slow law"] == pytest.approx(np.log(100) / 2, abs=2e-3)
    assert conv["slow law"] < split <= 5.0                   # the transient panel holds both
    path = fig_comparison(runs, tmp_path / "fig7.png", tol=0.01)
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_figure_7_without_convergence_still_draws(tmp_path):
    from zenform.runtime.figures.comparison import law_timing
    from zenform.runtime.figures.draw import fig_comparison

    t = np.arange(1001) * 1e-3
    flat = np.ones((1001, 1, 3))
    runs = {"stuck": _result(t, flat), "also stuck": _result(t, 2 * flat)}
    conv, split = law_timing(runs, 0.01)
    assert conv == {"stuck": None, "also stuck": None} and 0 < split <= 0.5
    assert fig_comparison(runs, tmp_path / "fig7.png").read_bytes()[:8] == PNG_MAGIC


def test_figure_6_of_a_slow_law_draws_logarithmic_intervals(tmp_path):
    from zenform.runtime.figures.triggers import fig_triggers

    rng = np.random.default_rng(3)
    ticks = [np.sort(rng.choice(3000, size=60, replace=False)) for _ in range(6)]   # ~0.5 s apart at 10 ms ticks
    path = fig_triggers(ticks, 0.01, 30.0, tmp_path / "fig6.png", 3.0, 2.0)
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_a_plug_in_laws_series_have_no_unit_unless_declared(tmp_path):
    from zenform.runtime.figures.draw import FIG_SERIES, _generic_jobs
    from zenform.runtime.figures.layout import Timing

    t = np.arange(11) * 0.1
    series = {"error": np.zeros((11, 2, 1)), "x": np.zeros((11, 2, 1))}
    timing = Timing(split=0.5, convergence=None, tol=0.01, criterion="|error| < 0.01")
    jobs = _generic_jobs(tmp_path, t, series, timing, {})
    specs = {job[1][-1].name: job[1][2] for job in jobs if job[0] == FIG_SERIES}
    assert len(specs) == 2 and {s.unit for s in specs.values()} == {""}
    specs = {job[1][-1].name: job[1][2] for job in _generic_jobs(tmp_path, t, series, timing, {"error": "m/s"})}
    assert specs["series_error.png"].unit == "m/s" and specs["series_x.png"].unit == ""
