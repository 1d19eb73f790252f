"""SimResult and the metrics for any law: every history entry is a series stored under its
own name, read back as written; convergence figures from an ``error`` series, None without."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from zenform.runtime.results.metrics import compute_metrics
from zenform.runtime.results.result import SERIES, SimResult


def scenario(n_ticks=10, tick=0.1):
    # the fields from_histories reads; agent set: not the paper's law (no formation error)
    return SimpleNamespace(n_ticks=n_ticks, time=SimpleNamespace(tick=tick),
                           agent=SimpleNamespace(cls="some.module:Law", params={}))


def histories(n=3, n_ticks=10, with_error=True):
    out = []
    for i in range(n):
        h = {"q": np.full((n_ticks + 1, 2, 2), float(i)), "s": np.arange(n_ticks + 1.0)}
        if with_error:
            h["error"] = np.exp(-np.arange(n_ticks + 1.0))[:, None] * (i + 1)
        out.append(h)
    return out


def test_series_are_stacked_stored_and_read_back():
    r = SimResult.from_histories(scenario(), histories(), [[0, 3], [], [9]], info={"a": 1})
    assert list(r.series) == ["error", "q", "s"]              # the paper's names first, then as given
    assert r.q.shape == (11, 3, 2, 2) and r.s.shape == (11, 3) and r.n_followers == 3
    arrays = r.arrays()
    assert list(arrays) == ["t", "error", "q", "s", "trigger_agent", "trigger_tick"]
    assert arrays["trigger_agent"].tolist() == [0, 0, 2] and arrays["trigger_tick"].tolist() == [0, 3, 9]
    back = SimResult.from_arrays(arrays)
    for name in r.series:
        assert np.array_equal(back.series[name], r.series[name])
    assert [k.tolist() for k in back.trigger_ticks] == [[0, 3], [], [9]]
    with pytest.raises(AttributeError, match="x"):
        r.x  # noqa: B018  # the attribute read raises: no such series for this law


def test_metrics_from_the_error_series_and_without_one():
    tick = 0.1
    with_error = compute_metrics(SimResult.from_histories(scenario(), histories(), [[0], [1], [2]]), tick)
    # |error| = 3 exp(-k) at worst: below 0.01 from k = 6 (0.0074) on
    assert with_error["convergence_time"] == pytest.approx(0.6)
    assert with_error["late_window"] == [0.5, 1.0]
    assert with_error["mean_abs_error_late"] == pytest.approx(np.mean(np.exp(-np.arange(5, 11.0))) * 2)
    assert with_error["control_variance_post"] is None        # no "u" series
    bare = compute_metrics(SimResult.from_histories(scenario(), histories(with_error=False), [[0], [1], [2]]), tick)
    assert set(bare) == set(with_error)                        # the same keys: readers never break
    assert bare["convergence_time"] is None and bare["mean_abs_error_late"] is None
    assert bare["triggers_total"] == 3 and bare["periodic_broadcasts"] == 30


def test_the_paper_names_keep_their_order():
    assert SERIES == ("x", "v", "u", "error", "w_hat", "w")
