"""A finished run replayed into a rerun recording in bulk: one ``send_columns`` per entity.

``log_run`` draws what the run's history has (``draw``): 3-D points and trails from an
``"x"`` series, the leader and the formation when the scenario has them, every broadcast as
arrows and an event row, and the plotted series per follower. The entities:
docs/runtime.md, "What a recording holds".
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from zenform.agents.formation import formation_trajectory, polygon_order
from zenform.agents.graphs import listeners
from zenform.agents.leader import leader_trajectory
from zenform.agents.scenario import scenario_from_dict
from zenform.runtime.recording.draw import (
    _arrow_rows,
    _fade,
    _geometry_samples,
    _palette,
    _rgba,
    _time,
    _trails,
    columns_of,
    component_colors,
    component_names,
    plot_views,
    plotted,
    positions_of,
    series_path,
)
from zenform.runtime.recording.stream import (
    DEFAULT_STRIDE,
    DEFAULT_TRAIL,
    TRAIL_SEGMENTS,
    default_blueprint,
    open_stream,
    recording_id_for,
    swarm_mode,
)
from zenform.runtime.results.rundir import load_manifest_and_result

# isort: split
import rerun as rr  # noqa: E402  (after rerun_stream: analytics are off)

if TYPE_CHECKING:
    from zenform.agents.scenario import Scenario
    from zenform.runtime.results.result import SimResult


class _Log:
    """A stream that remembers the entity paths it was given (``log_run``'s ``entities``)."""

    def __init__(self, stream: rr.RecordingStream):
        self.stream = stream
        self.entities: list[str] = []

    def _seen(self, path: str) -> None:
        if path not in self.entities:
            self.entities.append(path)

    def send(self, path: str, indexes, columns) -> None:
        self.stream.send_columns(path, indexes=indexes, columns=columns)
        self._seen(path)

    def static(self, path: str, archetype) -> None:
        self.stream.log(path, archetype, static=True)
        self._seen(path)


@dataclass(frozen=True)
class Geometry:
    """The 3-D samples of a run: every ``stride``-th sample ``idx`` (and the last)."""

    idx: np.ndarray               # (S,) sample indices
    time: rr.TimeColumn
    x: np.ndarray                 # (S, N, 3) float32
    x_all: np.ndarray             # (K, N, 3): every sample (the arrows)
    leader: np.ndarray | None     # (S, 3) when the scenario has a leader
    desired: np.ndarray | None    # (S, N, 3) float32, x_0 + sigma_i, with a formation too
    radius: float
    window: int                   # trail length in geometry samples
    step: int                     # trail point decimation (at most ~100 points)


def geometry_of(scenario: Scenario, result: SimResult, stride: int, trail: float) -> Geometry | None:
    """The run's 3-D geometry, or None when its history has no positions."""
    x_all = positions_of(result.series.get("x"))
    if x_all is None:
        return None
    tick = scenario.time.tick
    idx = _geometry_samples(len(result.t), stride)
    leader = desired = None
    if scenario.leader is not None:
        leader, _ = leader_trajectory(scenario.leader, result.t[idx])
        if scenario.formation is not None:
            sigma, _ = formation_trajectory(scenario.formation, result.t[idx])
            desired = (leader[:, None, :] + sigma).astype(np.float32)
    radius = float(max(0.02, 0.01 * np.ptp(x_all.reshape(-1, 3), axis=0).max()))
    window = max(TRAIL_SEGMENTS, int(round(trail / (tick * max(1, stride)))))
    return Geometry(idx, _time(idx, tick), x_all[idx].astype(np.float32), x_all, leader, desired, radius,
                    window, max(1, window // 100))


# ----------------------------------------------------------------------------- statics and geometry

def _log_leader(log: _Log, g: Geometry, leader: np.ndarray) -> None:
    x0 = leader.astype(np.float32)
    log.static("world/leader", rr.Points3D.from_fields(colors=[[20, 20, 20]], radii=[g.radius * 1.3],
                                                       labels=["leader"]))
    log.send("world/leader", [g.time], rr.Points3D.columns(positions=x0))
    log.static("world/leader/path", rr.LineStrips3D([x0], colors=[[60, 60, 60, 120]],
                                                    radii=rr.Radius.ui_points(1.0)))


def _log_followers(log: _Log, g: Geometry, colors: np.ndarray) -> None:
    """``world/followers/{i}`` (+ ``/trail``) and ``world/desired/{i}``, one entity each."""
    s_count = len(g.idx)
    for i in range(g.x.shape[1]):
        base = f"world/followers/{i}"
        log.static(base, rr.Points3D.from_fields(colors=[colors[i]], radii=[g.radius], labels=[f"follower {i}"]))
        log.send(base, [g.time], rr.Points3D.columns(positions=g.x[:, i]))
        strips = _trails(g.x[:, i], g.window, TRAIL_SEGMENTS)
        if g.step > 1:
            strips = strips[:, :, ::g.step]
        fade = np.tile(_fade(colors[i], TRAIL_SEGMENTS), (s_count, 1))
        log.send(base + "/trail", [g.time],
                 rr.LineStrips3D.columns(strips=strips.reshape(-1, *strips.shape[2:]), colors=fade)
                 .partition(np.full(s_count, TRAIL_SEGMENTS)))
        if g.desired is not None:
            d = f"world/desired/{i}"
            log.static(d, rr.Points3D.from_fields(colors=[_rgba(colors[i], 0.5)], radii=[g.radius * 0.6]))
            log.send(d, [g.time], rr.Points3D.columns(positions=g.desired[:, i]))


def _log_swarm(log: _Log, g: Geometry, colors: np.ndarray) -> None:
    """``world/swarm`` (+ ``/trail``) and ``world/swarm_desired``: all followers in one entity."""
    s_count, n = g.x.shape[:2]
    log.static("world/swarm", rr.Points3D.from_fields(colors=colors, radii=[g.radius],
                                                      labels=[str(i) for i in range(n)], show_labels=False))
    log.send("world/swarm", [g.time], rr.Points3D.columns(positions=g.x.reshape(-1, 3)).partition(np.full(s_count, n)))
    strips = np.stack([_trails(g.x[:, i], g.window, TRAIL_SEGMENTS) for i in range(n)], axis=1)
    if g.step > 1:
        strips = strips[:, :, :, ::g.step]
    fade = np.tile(np.concatenate([_fade(colors[i], TRAIL_SEGMENTS) for i in range(n)]), (s_count, 1))
    log.send("world/swarm/trail", [g.time],
             rr.LineStrips3D.columns(strips=strips.reshape(-1, *strips.shape[3:]), colors=fade)
             .partition(np.full(s_count, n * TRAIL_SEGMENTS)))
    if g.desired is not None:
        log.static("world/swarm_desired", rr.Points3D.from_fields(colors=_rgba(colors, 0.5), radii=[g.radius * 0.6]))
        log.send("world/swarm_desired", [g.time],
                 rr.Points3D.columns(positions=g.desired.reshape(-1, 3)).partition(np.full(s_count, n)))


def formation_strips(scenario: Scenario, x: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """(S, N, 3) actual and desired positions -> (S * 2, N + 1, 3): the closed polygons in
    formation-angle order, actual then desired at each sample."""
    order = polygon_order(scenario)
    closed = np.concatenate([order, order[:1]])
    poly = np.stack([x[:, closed], desired[:, closed]], axis=1).astype(np.float32)     # (S, 2, N+1, 3)
    return poly.reshape(-1, len(closed), 3)


def _log_formation(log: _Log, scenario: Scenario, g: Geometry, desired: np.ndarray) -> None:
    log.static("world/formation", rr.LineStrips3D.from_fields(colors=[[200, 30, 30], [120, 120, 120, 110]],
                                                              labels=["formation", "desired formation"],
                                                              show_labels=False))
    log.send("world/formation", [g.time], rr.LineStrips3D.columns(strips=formation_strips(scenario, g.x, desired))
             .partition(np.full(len(g.idx), 2)))


def _log_geometry(log: _Log, scenario: Scenario, g: Geometry, colors: np.ndarray, swarm: bool) -> None:
    log.static("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
    if g.leader is not None:
        _log_leader(log, g, g.leader)
    (_log_swarm if swarm else _log_followers)(log, g, colors)
    if g.desired is not None:
        _log_formation(log, scenario, g, g.desired)


# ----------------------------------------------------------------------------- broadcasts

def sorted_broadcasts(trigger_ticks) -> tuple[np.ndarray, np.ndarray]:
    """(senders, ticks k) of every broadcast, by tick then sender."""
    agents = np.concatenate([np.full(len(k), i, dtype=np.int64) for i, k in enumerate(trigger_ticks)]
                            or [np.zeros(0, np.int64)])
    ticks = np.concatenate([np.asarray(k, dtype=np.int64) for k in trigger_ticks] or [np.zeros(0, np.int64)])
    by_time = np.lexsort((agents, ticks))
    return agents[by_time], ticks[by_time]


def log_arrows(log: _Log, scenario: Scenario, x_all: np.ndarray, agents: np.ndarray, sent_at: np.ndarray,
               colors: np.ndarray, swarm: bool) -> None:
    """``world/broadcasts/{j}`` (one entity ``world/broadcasts`` in a swarm): an arrow from
    the sender to each listener at the sample it was sent (k + 1), with the state it carried."""
    n = x_all.shape[1]
    groups = [("world/broadcasts", np.ones(len(agents), bool))] if swarm else \
        [(f"world/broadcasts/{j}", agents == j) for j in range(n) if listeners(scenario.adjacency, j)]
    for path, mask in groups:
        if not mask.any():
            continue
        rows, lengths, origins, vectors, src = _arrow_rows(sent_at[mask], agents[mask], scenario, x_all)
        log.send(path, [_time(rows, scenario.time.tick)],
                 rr.Arrows3D.columns(origins=origins, vectors=vectors, colors=_rgba(colors[src], 0.9),
                                     radii=np.full(len(src), -1.5, dtype=np.float32))   # ui points
                 .partition(lengths))


def _log_broadcasts(log: _Log, scenario: Scenario, result: SimResult, g: Geometry | None,
                    colors: np.ndarray, swarm: bool) -> int:
    """Every broadcast: arrows (with positions) and one ``events/triggers`` row each,
    never downsampled. Returns the number of broadcasts."""
    agents, ticks = sorted_broadcasts(result.trigger_ticks)
    sent_at = ticks + 1                                                            # sample index
    if g is not None:
        log_arrows(log, scenario, g.x_all, agents, sent_at, colors, swarm)
    if len(ticks):
        fan = {j: list(listeners(scenario.adjacency, j)) for j in range(result.n_followers)}
        text = [f"follower {j} broadcast to {fan[j]}" for j in agents.tolist()]
        log.send("events/triggers", [_time(sent_at, scenario.time.tick)],
                 rr.TextLog.columns(text=text, color=colors[agents]))
    return int(len(ticks))


# ----------------------------------------------------------------------------- time series

def _log_series(log: _Log, tick: float, result: SimResult, plots: dict[str, int], colors: np.ndarray) -> None:
    """``plots/{name}/{i}``: every sample, the series' components as separate lines."""
    k_total = len(result.t)
    t_all = _time(np.arange(k_total), tick)
    for name, width in plots.items():
        series = result.series[name]
        for i in range(result.n_followers):
            path = f"{series_path(name, False, width)}/{i}"
            y = columns_of(series[:, i], width)
            log.static(path, rr.SeriesLines(names=component_names(i, width), colors=component_colors(colors[i], width),
                                            widths=[1.0]))
            log.send(path, [t_all], rr.Scalars.columns(scalars=y.reshape(-1)).partition(np.full(k_total, y.shape[1])))


def _log_intervals(log: _Log, tick: float, result: SimResult, colors: np.ndarray) -> None:
    """``plots/trigger_interval/{i}``: a marker per broadcast, the time since the previous one."""
    for i, k in enumerate(result.trigger_ticks):
        if len(k) == 0:
            continue
        k = np.asarray(k, dtype=np.int64)
        interval = np.diff(np.concatenate([[-1], k])) * tick
        path = f"plots/trigger_interval/{i}"
        log.static(path, rr.SeriesPoints(names=[f"follower {i}"], colors=[colors[i]], markers=["circle"],
                                         marker_sizes=[1.5]))
        log.send(path, [_time(k + 1, tick)], rr.Scalars.columns(scalars=interval))


def _log_swarm_series(log: _Log, tick: float, result: SimResult, plots: dict[str, int], colors: np.ndarray) -> None:
    """A swarm: one entity per series (a follower's norm, or its value if scalar), and
    ``plots/broadcasts_per_tick``."""
    n, k_total = result.n_followers, len(result.t)
    t_all = _time(np.arange(k_total), tick)
    for name, width in plots.items():
        path = series_path(name, True, width)
        log.static(path, rr.SeriesLines(names=[f"follower {i}" for i in range(n)], colors=colors, widths=[1.0]))
        y = np.asarray(result.series[name], dtype=float).reshape(k_total, n, -1)
        values = y[:, :, 0] if width == 1 else np.linalg.norm(y, axis=2)          # (K, N)
        log.send(path, [t_all], rr.Scalars.columns(scalars=values.reshape(-1)).partition(np.full(k_total, n)))
    _, ticks = sorted_broadcasts(result.trigger_ticks)
    counts = np.bincount(ticks + 1, minlength=k_total)[:k_total].astype(np.float64)
    log.static("plots/broadcasts_per_tick", rr.SeriesLines(names=["broadcasts"], colors=[[40, 40, 40]]))
    log.send("plots/broadcasts_per_tick", [t_all], rr.Scalars.columns(scalars=counts))


# ----------------------------------------------------------------------------- the whole run

def per_follower(series: dict) -> dict:
    """Follower 0's record of each stacked series (K, N, ...) -> (K, ...): what to plot."""
    return {name: np.asarray(arr)[:, 0] for name, arr in series.items() if np.ndim(arr) >= 2}


def log_run(stream: rr.RecordingStream, scenario: Scenario, result: SimResult, *,
            stride: int = DEFAULT_STRIDE, trail: float = DEFAULT_TRAIL, blueprint: bool = True) -> dict:
    """Write a whole run into ``stream`` in columns (one ``send_columns`` per entity).

    Returns counts of what was written: ``triggers`` (rows of ``events/triggers``, one per
    broadcast), ``geometry_samples`` (0 without positions), ``samples``, ``entities`` (list
    of paths), ``swarm``.
    """
    tick = scenario.time.tick
    n, k_total = result.n_followers, len(result.t)
    swarm, colors = swarm_mode(n), _palette(n)
    plots = plotted(scenario, per_follower(result.series), k_total)
    geo = geometry_of(scenario, result, stride, trail)
    log = _Log(stream)
    if blueprint:
        stream.send_blueprint(default_blueprint(n, plot_views(scenario, n, plots), spatial=geo is not None))
    if geo is not None:
        _log_geometry(log, scenario, geo, colors, swarm)
    triggers = _log_broadcasts(log, scenario, result, geo, colors, swarm)
    if swarm:
        _log_swarm_series(log, tick, result, plots, colors)
    else:
        _log_series(log, tick, result, plots, colors)
        _log_intervals(log, tick, result, colors)
    return {"triggers": triggers, "samples": k_total, "geometry_samples": 0 if geo is None else len(geo.idx),
            "entities": log.entities, "swarm": swarm}


def replay_run(run_dir: str | Path, *, rrd: str | Path | None = None, spawn: bool = False,
               connect: str | None = None, stride: int = DEFAULT_STRIDE, trail: float = DEFAULT_TRAIL) -> dict:
    """Turn a finished run directory (either engine, any law) into a recording: to the file
    ``rrd``, a spawned viewer or a viewer at ``connect``. Returns ``log_run``'s counts plus
    ``rrd`` and ``recording_id``."""
    manifest, result = load_manifest_and_result(run_dir)
    scenario = scenario_from_dict(manifest["scenario"], source=str(Path(run_dir) / "manifest.json"))
    recording_id = recording_id_for(manifest)
    stream = open_stream(recording_id, rrd=rrd, spawn=spawn, connect=connect)
    stream.send_recording_name(f"{manifest.get('name', 'run')} ({manifest.get('engine', '?')})")
    counts = log_run(stream, scenario, result, stride=stride, trail=trail)
    stream.flush()
    if rrd is not None:
        stream.disconnect()
    return {**counts, "rrd": None if rrd is None else str(rrd), "recording_id": recording_id}
