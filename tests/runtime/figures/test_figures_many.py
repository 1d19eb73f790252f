"""A large group's figures: a band of all followers and a few named ones, a short legend,
a number of drawn lines that does not grow with the group."""

import tomllib

import numpy as np
import pytest
from matplotlib.lines import Line2D

from zenform.agents.scenario import scenario_from_dict
from zenform.runtime.figures import crowd
from zenform.runtime.figures import paths as figure_paths
from zenform.runtime.figures import series as figure_series
from zenform.runtime.figures import triggers as figure_triggers
from zenform.runtime.figures.draw import write_figures
from zenform.runtime.figures.paths import group_indices

from .test_figures import PAPER, PAPER_FIGURES, _attributes_only, assert_pngs

N = 40


def ring(n: int, duration: float):
    """The paper's scenario on a ring of ``n`` followers started on a circle."""
    data = tomllib.loads(PAPER.read_text())
    data["compare_with_paper"] = False
    data["graph"] = dict(type="ring", n=n, k=1, leader=[0])
    data["formation"].pop("phases_deg", None)
    for key in ("positions", "velocities"):
        data["followers"].pop(key, None)
    data["followers"]["layout"] = "circle"
    data["time"]["duration"] = duration
    return scenario_from_dict(data)


@pytest.fixture
def drawn(monkeypatch):
    """The figures each figure function saves, by file name (closed, their artists kept)."""
    figures = {}
    for module in (figure_paths, figure_series, figure_triggers):
        original = module.save

        def keep(fig, path, *args, original=original):
            figures[path.name] = fig
            return original(fig, path, *args)

        monkeypatch.setattr(module, "save", keep)
    return figures


def legend_entries(fig) -> int:
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return sum(len(leg.get_texts()) for leg in legends)


def lines(fig) -> int:
    return sum(len(ax.get_lines()) for ax in fig.axes)


def test_a_large_group_has_a_short_legend_and_few_lines(tmp_path, drawn):
    from zenform.runtime.engine.reference import run_reference

    scenario = ring(N, 0.05)
    paths = write_figures(tmp_path, scenario, run_reference(scenario))
    assert_pngs(paths, tmp_path, PAPER_FIGURES)
    assert set(drawn) == set(PAPER_FIGURES)
    for name, fig in drawn.items():
        assert legend_entries(fig) < 10, name
        assert lines(fig) < N, name                     # no line per follower per panel
    assert len(drawn["fig3_errors.png"].legends[-1].get_texts()) <= 4     # the band and three named at most


def test_a_large_group_with_a_crashed_follower(tmp_path, drawn):
    scenario = ring(N, 0.3)
    result = _attributes_only(scenario)                 # a spike in u
    for name in ("x", "v", "u", "error", "w_hat", "w"):
        getattr(result, name)[:, 1] = np.nan            # follower 1 crashed at once: no samples
    paths = write_figures(tmp_path, scenario, result)
    assert_pngs(paths, tmp_path, PAPER_FIGURES)
    labels = [t.get_text() for leg in drawn["fig3_errors.png"].legends for t in leg.get_texts()]
    assert any(label.startswith(f"all {N} followers") for label in labels)
    assert not any(label.startswith("follower 1,") for label in labels)   # neither largest nor smallest


def test_up_to_the_threshold_every_follower_has_an_entry(tmp_path, drawn):
    n = crowd.MANY_FOLLOWERS
    assert not crowd.is_many(n) and crowd.is_many(n + 1)
    scenario = ring(n, 0.05)
    write_figures(tmp_path, scenario, _attributes_only(scenario))
    labels = [t.get_text() for leg in drawn["fig3_errors.png"].legends for t in leg.get_texts()]
    shown = sorted((label for label in labels if label.startswith("follower")), key=lambda s: int(s.split()[1]))
    assert shown == [f"follower {i}" for i in range(n)]


def test_named_followers_are_the_largest_the_smallest_and_follower_0():
    named = crowd.named_followers(np.array([2.0, 5.0, np.nan, 1.0]), "x")
    assert named.index == (1, 3, 0)
    assert named.labels == ("follower 1, largest x", "follower 3, smallest x", "follower 0")
    same = crowd.named_followers(np.array([9.0, 1.0, 3.0]), "x")
    assert same.index == (0, 1) and same.labels[0] == "follower 0, largest x"
    assert crowd.named_followers(np.full(3, np.nan), "x").index == (0,)
    assert len({str(s) for s in crowd.named_followers(np.array([1.0, 5.0, 0.0]), "x").styles}) == 3


def test_a_large_groups_paths_keep_the_ends_and_both_halves():
    idx = group_indices(30_001, 2_500, 200)
    assert idx[0] == 0 and idx[-1] == 30_000 and 2_499 in idx
    assert np.all(np.diff(idx) > 0) and len(idx) <= 204
    assert 80 <= np.sum(idx < 2_500) <= 102
    assert np.array_equal(group_indices(50, 50, 200), np.arange(50))


def test_band_handle_names_the_group():
    handle = crowd.band_handle(1024)
    assert handle.get_label() == "all 1,024 followers, min to max"
    assert all(isinstance(h, Line2D) for h in crowd.named_handles(crowd.named_followers(np.ones(3), "x")))
