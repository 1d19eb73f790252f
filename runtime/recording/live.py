"""Live recording of a distributed run: each follower's process logs its own part
(``AgentRecorder``), and the launcher logs the parts no agent owns (``log_shared``).

All parts go into one recording (the same application and recording ids), merged with
``stream.merge_rrd``, with the entities of ``replay.log_run``. For the paper's law a receiver
draws each delivery as an arrow from the sender's broadcast position, grey where faults
dropped it. A plug-in law's arrows are drawn by the launcher after the run. A failure warns
once and stops the logging; the run goes on unchanged.
"""

from __future__ import annotations

import numpy as np

from zenform.agents.formation import formation_trajectory
from zenform.agents.graphs import listeners
from zenform.agents.leader import leader_trajectory
from zenform.runtime.recording.draw import (
    _fade,
    _geometry_samples,
    _palette,
    _rgba,
    _time,
    _trails,
    columns_of,
    component_colors,
    component_names,
    has_formation,
    paper_law,
    plot_views,
    plotted,
    positions_of,
    series_path,
)
from zenform.runtime.recording.replay import _Log, formation_strips, log_arrows, per_follower, sorted_broadcasts
from zenform.runtime.recording.stream import (
    DEFAULT_STRIDE,
    DEFAULT_TRAIL,
    TRAIL_SEGMENTS,
    default_blueprint,
    swarm_mode,
    warn_once,
)

# isort: split
import rerun as rr  # noqa: E402  (after rerun_stream: analytics are off)

DROPPED_RGBA = [150, 150, 150, 200]


class AgentRecorder:
    """What one follower's process logs of a live distributed run, in small column batches.

    The agent already records its history (``agent.history()``), so the per-tick cost is a
    list append on a broadcast or a delivery; every ``flush_ticks`` ticks (and at the end)
    the samples since the last flush go out as ``send_columns``, the same entities
    ``log_run`` writes: ``world/followers/{i}`` (+ ``/trail``) and, with a formation,
    ``world/desired/{i}`` (every ``stride``-th sample), the plotted series (the paper's
    ``plots/error/{i}``, ``plots/u/{i}``; a plug-in law's every series, known at the first
    flush), ``plots/trigger_interval/{i}`` and a row of ``events/triggers`` per broadcast it
    sent, and, as the receiver under the paper's law, ``world/broadcasts/{j}/{i}``: an arrow
    from sender j's broadcast position to its own at the tick it was sent, grey and labelled
    "dropped" where the fault inbox dropped it.
    """

    def __init__(self, stream, scenario, i: int, *, stride: int = DEFAULT_STRIDE,
                 trail: float = DEFAULT_TRAIL, flush_ticks: int = 250, flush_timeout: float | None = None):
        self.stream, self.scenario, self.i = stream, scenario, int(i)
        self.flush_timeout = flush_timeout    # a viewer that is not there must not hold the run up
        self.n = int(scenario.n_followers)
        self.tick = float(scenario.time.tick)
        self.n_ticks = int(scenario.n_ticks)
        self.stride = max(1, int(stride))
        self.window = max(TRAIL_SEGMENTS, int(round(trail / (self.tick * self.stride))))
        self.flush_ticks = max(1, int(flush_ticks))
        self.color = _palette(self.n)[self.i]
        self.fan = sorted(listeners(scenario.adjacency, self.i))
        self.paper = paper_law(scenario)
        self.formation = has_formation(scenario)
        self.plots: dict[str, int] | None = {"error": 3, "u": 3} if self.paper else None   # a law's: first flush
        self.done = 0                       # samples [0, done) are logged
        self.sent: list[int] = []           # ticks k of our broadcasts (sample k + 1)
        self.prev_sent = -1
        self.arrivals: list[tuple[int, int, np.ndarray, bool]] = []   # (sample, j, x_j, dropped)
        self.ok = True
        self.triggers_logged = 0
        if self.paper:
            pos = np.asarray(scenario.followers.positions, dtype=float).reshape(-1, 3)
            self.radius = float(max(0.02, 0.02 * np.ptp(pos, axis=0).max()))
            self._guard(self._statics, True)

    # -- hooks called by the agent loop (cheap)
    def broadcast(self, k: int) -> None:
        self.sent.append(int(k))

    def received(self, j: int, sent_tick: int, position, dropped: bool) -> None:
        if self.paper:                      # a plug-in's broadcast is not a position: see log_shared
            self.arrivals.append((int(sent_tick) + 1, int(j), np.asarray(position, dtype=np.float32), bool(dropped)))

    def maybe_flush(self, agent, k: int) -> None:
        if self.ok and k - self.done >= self.flush_ticks:
            self._guard(self._flush, agent, k, False)

    def finish(self, agent, k: int) -> None:
        """Log what is left up to sample ``k`` (the last one the record holds), flush and
        close the stream. Called once; later calls do nothing."""
        if self.stream is None:
            return
        if self.ok and k >= 0:
            self._guard(self._flush, agent, min(int(k), self.n_ticks), True)
        try:
            if self.flush_timeout is None:
                self.stream.flush()
            else:
                self.stream.flush(timeout_sec=self.flush_timeout)
            self.stream.disconnect()
        except Exception as exc:  # noqa: BLE001
            warn_once(f"follower {self.i}", exc)
        self.stream = None

    # -- internals
    def _guard(self, fn, *args) -> None:
        try:
            fn(*args)
        except Exception as exc:  # noqa: BLE001 - visualisation never stops a run
            self.ok = False
            warn_once(f"follower {self.i}", exc)

    def _statics(self, points: bool) -> None:
        s, i, c = self.stream, self.i, self.color
        if points:
            s.log(f"world/followers/{i}", rr.Points3D.from_fields(colors=[c], radii=[self.radius],
                                                                  labels=[f"follower {i}"]), static=True)
        if points and self.formation:
            s.log(f"world/desired/{i}", rr.Points3D.from_fields(colors=[_rgba(c, 0.5)], radii=[self.radius * 0.6]),
                  static=True)
        assert self.plots is not None, "set before the statics: the paper's at the start, a law's at its first flush"
        for name, width in self.plots.items():
            s.log(f"{series_path(name, False, width)}/{i}",
                  rr.SeriesLines(names=component_names(i, width), colors=component_colors(c, width), widths=[1.0]),
                  static=True)
        s.log(f"plots/trigger_interval/{i}", rr.SeriesPoints(names=[f"follower {i}"], colors=[c], markers=["circle"],
                                                             marker_sizes=[1.5]), static=True)

    def _paper_batch(self, rec: dict, a: int, b: int):
        """The paper's law, samples [a, b): positions (K, 3), {error, u} and the desired points."""
        x = np.asarray(rec["x"], dtype=float)
        t = np.arange(a, b) * self.tick
        x0, _ = leader_trajectory(self.scenario.leader, t)
        sigma, _ = formation_trajectory(self.scenario.formation, t)
        err = x[a:b] - x0 - sigma[:, self.i]
        return x, {"error": err, "u": np.asarray(rec["u"], dtype=float)[a:b]}, x0 + sigma[:, self.i]

    def _law_batch(self, rec: dict, a: int, b: int):
        """A plug-in law, samples [a, b): positions (K, 3) or None, its series, no desired points."""
        x = positions_of(rec.get("x"))
        if self.plots is None:              # the first flush: now the history's entries are known
            self.plots = plotted(self.scenario, rec, self.n_ticks + 1)
            if x is not None:
                seen = x[:b]
                self.radius = float(max(0.02, 0.01 * np.nan_to_num(np.ptp(seen, axis=0)).max()))
            self._statics(x is not None)
        return x, {name: columns_of(np.asarray(rec[name])[a:b], w) for name, w in self.plots.items()}, None

    def _flush(self, agent, upto: int, final: bool) -> None:
        """Log samples [done, upto] (the agent's record holds samples 0..upto)."""
        a, b = self.done, int(upto) + 1
        if b > a:
            rec = agent.history()
            x, series, desired = (self._paper_batch if self.paper else self._law_batch)(rec, a, b)
            ks = np.arange(a, b)
            assert self.plots is not None, "the batch above set a law's plots"
            for name, y in series.items():
                y = y.reshape(len(ks), -1)
                self.stream.send_columns(f"{series_path(name, False, self.plots[name])}/{self.i}",
                                         indexes=[_time(ks, self.tick)],
                                         columns=rr.Scalars.columns(scalars=y.reshape(-1))
                                         .partition(np.full(len(ks), y.shape[1])))
            if x is not None:
                self._geometry(x, ks, desired, final)
            self.done = b
            if self.paper:
                self._arrows(x, upto, final)
        self._triggers(upto)

    def _geometry(self, x: np.ndarray, ks: np.ndarray, desired: np.ndarray | None, final: bool) -> None:
        """Points (and desired points) every ``stride``-th sample of the batch ``ks``, trails."""
        s, i, tick, a = self.stream, self.i, self.tick, int(ks[0])
        geo = ks[ks % self.stride == 0]
        if final and self.n_ticks not in geo and a <= self.n_ticks <= ks[-1]:
            geo = np.append(geo, self.n_ticks)
        if not len(geo):
            return
        s.send_columns(f"world/followers/{i}", indexes=[_time(geo, tick)],
                       columns=rr.Points3D.columns(positions=x[geo].astype(np.float32)))
        if desired is not None:
            s.send_columns(f"world/desired/{i}", indexes=[_time(geo, tick)],
                           columns=rr.Points3D.columns(positions=desired[geo - a].astype(np.float32)))
        # trails: the geometry samples before this batch give the window its past
        all_geo = np.arange(0, geo[0], self.stride)
        past = all_geo[max(0, len(all_geo) - self.window):]
        hist = np.concatenate([x[past], x[geo]]).astype(np.float32)
        strips = _trails(hist, self.window, TRAIL_SEGMENTS)[len(past):]
        step = max(1, self.window // 100)
        if step > 1:
            strips = strips[:, :, ::step]
        fade = np.tile(_fade(self.color, TRAIL_SEGMENTS), (len(geo), 1))
        s.send_columns(f"world/followers/{i}/trail", indexes=[_time(geo, tick)],
                       columns=rr.LineStrips3D.columns(strips=strips.reshape(-1, *strips.shape[2:]),
                                                       colors=fade).partition(np.full(len(geo), TRAIL_SEGMENTS)))

    def _triggers(self, upto: int) -> None:
        ready = [k for k in self.sent if k + 1 <= upto]
        if not ready:
            return
        self.sent = self.sent[len(ready):]
        k = np.asarray(ready, dtype=np.int64)
        interval = np.diff(np.concatenate([[self.prev_sent], k])) * self.tick
        self.prev_sent = int(k[-1])
        s, i = self.stream, self.i
        s.send_columns("events/triggers", indexes=[_time(k + 1, self.tick)],
                       columns=rr.TextLog.columns(text=[f"follower {i} broadcast to {self.fan}"] * len(k),
                                                  color=np.tile(self.color, (len(k), 1))))
        s.send_columns(f"plots/trigger_interval/{i}", indexes=[_time(k + 1, self.tick)],
                       columns=rr.Scalars.columns(scalars=interval))
        self.triggers_logged += len(k)

    def _arrows(self, x: np.ndarray, upto: int, final: bool) -> None:
        """Arrows j -> me of the deliveries up to ``upto`` (those at ``upto`` itself wait for
        the next batch unless ``final``: their clearing row depends on the next tick)."""
        take = [r for r in self.arrivals if r[0] < upto or final]
        if not take:
            return
        self.arrivals = [r for r in self.arrivals if not (r[0] < upto or final)]
        by_sender: dict[int, list] = {}
        for r in take:
            by_sender.setdefault(r[1], []).append(r)
        for j, rows in by_sender.items():
            self._arrow_column(j, rows, x)

    def _arrow_column(self, j: int, rows: list, x: np.ndarray) -> None:
        samples = np.array([r[0] for r in rows], dtype=np.int64)
        origins = np.stack([r[2] for r in rows]).astype(np.float32)
        vectors = (x[samples].astype(np.float32) - origins)
        dropped = np.array([r[3] for r in rows])
        colors = np.where(dropped[:, None], np.array([DROPPED_RGBA], np.uint8),
                          _rgba(_palette(self.n)[j], 0.9)[None, :]).astype(np.uint8)
        labels = np.where(dropped, "dropped", "")
        clear = np.setdiff1d(samples + 1, samples)
        clear = clear[clear <= self.n_ticks]
        all_rows = np.concatenate([samples, clear])
        lengths = np.concatenate([np.ones(len(samples), np.int64), np.zeros(len(clear), np.int64)])
        order = np.argsort(all_rows, kind="stable")
        self.stream.send_columns(
            f"world/broadcasts/{j}/{self.i}", indexes=[_time(all_rows[order], self.tick)],
            columns=rr.Arrows3D.columns(origins=origins, vectors=vectors, colors=colors,
                                        labels=labels.tolist(),
                                        radii=np.full(len(samples), -1.5, dtype=np.float32))
            .partition(lengths[order]))


# ----------------------------------------------------------------------------- the launcher's part

def _shared_before(stream, scenario, idx: np.ndarray, blueprint: bool) -> None:
    """Before the run: the paper's blueprint, the view coordinates, the leader if any."""
    tick = float(scenario.time.tick)
    if blueprint and paper_law(scenario):
        stream.send_blueprint(default_blueprint(int(scenario.n_followers)))
    stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    if scenario.leader is None:
        return
    x0, _ = leader_trajectory(scenario.leader, idx * tick)
    stream.log("world/leader", rr.Points3D.from_fields(colors=[[20, 20, 20]], radii=[0.03],
                                                       labels=["leader"]), static=True)
    stream.send_columns("world/leader", indexes=[_time(idx, tick)],
                        columns=rr.Points3D.columns(positions=x0.astype(np.float32)))
    stream.log("world/leader/path", rr.LineStrips3D([x0.astype(np.float32)], colors=[[60, 60, 60, 120]],
                                                    radii=rr.Radius.ui_points(1.0)), static=True)


def _shared_after(stream, scenario, result, idx: np.ndarray, blueprint: bool) -> None:
    """After the run: the formation polygon (actual and desired) when the scenario has one;
    for a plug-in law also its blueprint (its series are known now) and the arrows."""
    n, tick = int(scenario.n_followers), float(scenario.time.tick)
    x_all = positions_of(result.series.get("x"))
    if not paper_law(scenario):
        if blueprint:
            plots = plotted(scenario, per_follower(result.series), len(result.t))
            stream.send_blueprint(default_blueprint(n, plot_views(scenario, n, plots), spatial=x_all is not None))
        if x_all is not None:
            agents, ticks = sorted_broadcasts(result.trigger_ticks)
            log_arrows(_Log(stream), scenario, x_all, agents, ticks + 1, _palette(n), swarm_mode(n))
    if x_all is None or not has_formation(scenario):
        return
    x0, _ = leader_trajectory(scenario.leader, idx * tick)
    sigma, _ = formation_trajectory(scenario.formation, idx * tick)
    stream.log("world/formation", rr.LineStrips3D.from_fields(
        colors=[[200, 30, 30], [120, 120, 120, 110]], labels=["formation", "desired formation"],
        show_labels=False), static=True)
    stream.send_columns("world/formation", indexes=[_time(idx, tick)],
                        columns=rr.LineStrips3D.columns(strips=formation_strips(scenario, x_all[idx],
                                                                                x0[:, None, :] + sigma))
                        .partition(np.full(len(idx), 2)))


def log_shared(stream, scenario, result=None, *, stride: int = DEFAULT_STRIDE, blueprint: bool = True) -> None:
    """The parts of a live run no single agent owns, logged by the launcher: before the run
    (no ``result``) the blueprint and the leader (``world/leader`` every ``stride``-th
    sample, ``world/leader/path``); after it (with ``result``) the formation polygon
    ``world/formation``, actual and desired, and for a plug-in law its blueprint and the
    broadcast arrows. Non-strict."""
    try:
        idx = _geometry_samples(int(scenario.n_ticks) + 1, stride)
        if result is None:
            _shared_before(stream, scenario, idx, blueprint)
        else:
            _shared_after(stream, scenario, result, idx, blueprint)
        stream.flush()
    except Exception as exc:  # noqa: BLE001
        warn_once("launcher", exc)
