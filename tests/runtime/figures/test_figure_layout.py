"""The figures' choices as pure functions: windows, decimation, the symlog axis and its note."""

import numpy as np
import pytest

from zenform.runtime.figures.layout import (
    RASTER_TICKS,
    axis_choice,
    broadcast_rate,
    envelope,
    nice_ceil,
    raster_windows,
    thinned_indices,
    transient_end,
)


@pytest.mark.parametrize("x, expected", [(0.7, 1.0), (1.0, 1.0), (1.2, 2.0), (2.1, 2.5), (3.0, 5.0), (6.0, 10.0),
                                         (0.0213, 0.025), (1278.0, 2000.0)])
def test_nice_ceil(x, expected):
    assert nice_ceil(x) == pytest.approx(expected)


def test_nice_ceil_rejects_non_positive():
    with pytest.raises(ValueError):
        nice_ceil(0.0)


def test_transient_end_follows_convergence_and_stays_in_the_first_half():
    assert transient_end(30.0, 0.001, 1.073) == 2.5        # 2 x 1.073 rounded up to a nice number
    assert transient_end(30.0, 0.001, 0.639) == 2.0
    assert transient_end(30.0, 0.001, None) == 5.0          # a tenth of the run, rounded up
    assert transient_end(0.5, 0.001, None) == 0.05
    assert transient_end(2.0, 0.001, 1.9) == 1.0            # never past half the run
    assert transient_end(30.0, 0.001, 0.0) == 0.02          # at least 20 ticks


def test_envelope_holds_every_sample_and_ignores_nan():
    rng = np.random.default_rng(0)
    t = np.arange(30001) * 1e-3
    y = rng.normal(size=(30001, 4, 3))
    y[20000:, 2] = np.nan                                   # follower 2 crashed at t = 20 s
    env = envelope(t, y, 600)
    assert env.decimated and env.lo.shape == (600, 4, 3) and env.t.shape == (600,)
    starts = np.unique(np.linspace(0, len(t), 601).astype(int)[:-1])
    ends = np.append(starts[1:], len(t))
    for j in (0, 1, 299, 599):
        chunk = y[starts[j]:ends[j]]
        np.testing.assert_array_equal(env.lo[j], np.nanmin(chunk, axis=0) if j < 300 else np.fmin.reduce(chunk, axis=0))
        np.testing.assert_array_equal(env.hi[j], np.fmax.reduce(chunk, axis=0))
    finite = ~np.isnan(env.lo[:, 2])
    assert finite[:399].all() and not finite[401:].any()    # after the crash the band is NaN
    np.testing.assert_allclose(env.mean[10], y[starts[10]:ends[10]].mean(axis=0))
    assert np.all(env.t[1:] > env.t[:-1])


def test_envelope_leaves_short_series_alone():
    t = np.arange(1000) * 1e-3
    y = np.sin(t)[:, None]
    env = envelope(t, y, 600)
    assert not env.decimated and env.lo is y and len(env.t) == 1000


def test_axis_choice_symlog_for_the_input_spike_with_the_peak_stated():
    t = np.arange(2500) * 1e-3
    u = 10 * np.sin(40 * t)[:, None] * np.ones((1, 4))
    u[0, 1] = 2.59e6                                        # the t = 0 spike of the paper's input
    u[1, 3] = -1.1e6
    choice = axis_choice(t, u, settled=u[100:], symbol="$u_{x}$", unit="N")
    assert choice.scale == "symlog"
    assert choice.linthresh == 10.0                         # the power of ten above the settled 99th percentile
    assert "peak |$u_{x}$| = 2.59e+06 N at t = 0.000 s" in choice.note
    assert "linear within ±10 N" in choice.note
    ticks = np.array(choice.ticks)
    np.testing.assert_array_equal(ticks, -ticks[::-1])      # symmetric about 0
    assert 0.0 in ticks and ticks.max() >= 2.59e6


def test_axis_choice_linear_without_a_spike():
    t = np.arange(2500) * 1e-3
    e = np.exp(-5 * t)[:, None, None] * np.array([1.0, -1.0, 0.5])
    choice = axis_choice(t, e[:, :, 0])
    assert choice.scale == "linear" and choice.note is None
    assert axis_choice(t, np.full((2500, 2), np.nan)).scale == "linear"


def test_raster_windows_are_short_enough_to_resolve_single_broadcasts():
    first, settled = raster_windows(30.0, 0.001, 2.5)
    assert first == (0.0, pytest.approx(RASTER_TICKS * 0.001))
    assert 2.5 <= settled[0] and settled[1] <= 30.0
    assert settled[1] - settled[0] == pytest.approx(RASTER_TICKS * 0.001)
    assert raster_windows(0.3, 0.001, 0.03) == [(0.0, 0.15), (0.15, 0.3)]


def test_broadcast_rate_counts_per_second():
    ticks = np.arange(1, 2000, 2)                           # a broadcast every other tick for 2 s
    edges, rate = broadcast_rate(ticks, 2000, 0.001, 500)
    np.testing.assert_allclose(edges, [0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_array_equal(rate, 500.0)              # exact: every bin holds 250 broadcasts
    edges, rate = broadcast_rate(np.arange(1050), 1050, 0.001, 500)   # every tick, a short last bin
    np.testing.assert_allclose(edges, [0, 0.5, 1.0, 1.05])
    np.testing.assert_allclose(rate, 1000.0)


def test_thinned_indices_keep_the_transient_and_the_end():
    idx = thinned_indices(30001, 2500, 3000)
    np.testing.assert_array_equal(idx[:2500], np.arange(2500))
    assert idx[-1] == 30000 and len(idx) <= 2500 + 3000 + 1 and np.all(np.diff(idx) > 0)
    np.testing.assert_array_equal(thinned_indices(100, 10, 1000), np.arange(100))
