"""Rerun recordings of a run: a finished run directory replayed in bulk, and live agent ticks.

Everything is on one ``sim_time`` timeline (a duration: sample k at k * tick; a broadcast at
the end of tick k is shown at (k + 1) * tick, with the state it carried). Entities:

```
world/leader                  Points3D, the leader             (every ``stride``-th sample)
world/leader/path             LineStrips3D, static: the leader's whole path
world/followers/{i}           Points3D, follower i             (every ``stride``-th sample)
world/followers/{i}/trail     LineStrips3D: its last ``trail`` seconds, fading into the past
world/desired/{i}             Points3D: x_0 + sigma_i, where follower i should be
world/formation               LineStrips3D: the polygon in formation-angle order, actual and desired
world/broadcasts/{j}          Arrows3D: sender j to each listener, at the tick it was sent
plots/error/{i}               Scalars (x, y, z) of x_i - x_0 - sigma_i, every sample
plots/u/{i}                   Scalars (x, y, z) of the control input, every sample
plots/trigger_interval/{i}    Scalars marker per broadcast: time since the previous one (s)
events/triggers               TextLog, one row per broadcast (every one, never downsampled)
```

With ``SWARM_THRESHOLD`` (16) or more followers the per-agent entities would slow the viewer,
so the swarm is batched: ``world/swarm`` (+ ``/trail``), ``world/swarm_desired``,
``world/broadcasts`` (all senders), ``plots/error_norm`` and ``plots/u_norm`` (one series per
follower in one entity), ``plots/broadcasts_per_tick``; ``events/triggers`` stays one row per
broadcast.

Analytics: rerun's viewer and SDK send usage analytics unless their config file says no
(what ``rerun analytics disable`` writes). Importing this module writes that opt-out before
rerun is imported (``analytics_off``), so every process of ours that records, and every
viewer it spawns, stays off the network.
"""

from __future__ import annotations

import json
import os
import sys
import uuid
import warnings
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

SWARM_THRESHOLD = 16
TIMELINE = "sim_time"
APPLICATION_ID = "zenform"
DEFAULT_STRIDE = 10          # 3-D geometry every 10th tick (10 ms at the paper's 1 ms tick)
DEFAULT_TRAIL = 2.0          # seconds of trail behind each follower
TRAIL_SEGMENTS = 4           # the trail fades in this many steps


# ----------------------------------------------------------------------------- analytics

def _analytics_paths() -> tuple[Path, Path]:
    """Where rerun (Rust ``directories::ProjectDirs::from("", "", "rerun")``) keeps its
    analytics config file and pending-event folder."""
    home = Path.home()
    if sys.platform == "darwin":
        base = home / "Library" / "Application Support" / "rerun"
        return base / "analytics.json", base / "analytics"
    if sys.platform == "win32":
        roaming = Path(os.environ.get("APPDATA", home / "AppData" / "Roaming"))
        local = Path(os.environ.get("LOCALAPPDATA", home / "AppData" / "Local"))
        return roaming / "rerun" / "config" / "analytics.json", local / "rerun" / "data" / "analytics"

    def xdg(var: str, default: Path) -> Path:
        value = os.environ.get(var, "")
        return Path(value) if value and os.path.isabs(value) else default

    config = xdg("XDG_CONFIG_HOME", home / ".config") / "rerun" / "analytics.json"
    data = xdg("XDG_DATA_HOME", home / ".local" / "share") / "rerun" / "analytics"
    return config, data


def analytics_off() -> Path | None:
    """Turn rerun's usage analytics off for this process and every process it starts.

    rerun 0.41 has no environment variable that disables analytics (``FORCE_RERUN_ANALYTICS``
    only forces them on, ``CI`` turns them off as a side effect). Its opt-out is the config
    file ``rerun analytics disable`` writes, ``{"analytics_enabled": false, ...}``, read by
    the SDK and the viewer alike; this writes the same file (keeping an existing id) unless
    it already says disabled, and drops ``FORCE_RERUN_ANALYTICS`` from the environment.
    Where the file cannot be written (a read-only home), ``CI=1`` is set instead, which the
    analytics pipeline also honours. Never raises; returns the config path, or None.
    """
    os.environ.pop("FORCE_RERUN_ANALYTICS", None)
    try:
        config_path, data_path = _analytics_paths()
        config: dict = {}
        if config_path.exists():
            try:
                config = json.loads(config_path.read_text())
            except (OSError, ValueError):
                config = {}
            if config.get("analytics_enabled") is False:
                return config_path
        config = {
            "analytics_enabled": False,
            "analytics_id": config.get("analytics_id") or uuid.uuid4().hex,
            "metadata": config.get("metadata") or {},
            "config_file_path": str(config_path),
            "data_dir_path": str(data_path),
        }
        config_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = config_path.with_name(f".{config_path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(config))
        os.replace(tmp, config_path)
        return config_path
    except (OSError, RuntimeError):        # RuntimeError: Path.home() without a home
        os.environ["CI"] = os.environ.get("CI") or "1"
        return None


analytics_off()                    # before rerun is imported, in every process that records

import rerun as rr  # noqa: E402
import rerun.blueprint as rrb  # noqa: E402

from zenform.agents.formation import formation_trajectory  # noqa: E402
from zenform.agents.leader import leader_trajectory  # noqa: E402
from zenform.runtime.traffic_model import listeners  # noqa: E402

if TYPE_CHECKING:
    from zenform.agents.scenario import Scenario
    from zenform.runtime.result import SimResult


# ----------------------------------------------------------------------------- streams

def recording_id_for(manifest: dict) -> str:
    """The run's ``run_id`` (distributed runtime) or else its scenario name."""
    return str(manifest.get("run_id") or (manifest.get("info") or {}).get("run_id")
               or manifest.get("name") or "zenform")


def open_stream(recording_id: str, *, rrd: str | Path | None = None, spawn: bool = False,
                connect: str | None = None, blueprint=None) -> rr.RecordingStream:
    """A recording stream with application id ``zenform`` and the given recording id,
    writing to ``rrd``, a spawned viewer or a viewer at ``connect`` (a ``rerun+http://`` URL).
    Several processes opening the same ids write into one recording."""
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    if rrd is not None:
        stream.save(rrd, default_blueprint=blueprint)
    elif spawn:
        stream.spawn(default_blueprint=blueprint)
    elif connect is not None:
        stream.connect_grpc(connect, default_blueprint=blueprint)
    return stream


def swarm_mode(n: int) -> bool:
    return n >= SWARM_THRESHOLD


def default_blueprint(n: int) -> rrb.Blueprint:
    """3-D view on the left; errors, inputs, trigger intervals and the event log on the right."""
    if swarm_mode(n):
        plots = [rrb.TimeSeriesView(origin="plots/error_norm", name="||error|| (m)"),
                 rrb.TimeSeriesView(origin="plots/u_norm", name="||u||"),
                 rrb.TimeSeriesView(origin="plots/broadcasts_per_tick", name="broadcasts per tick")]
    else:
        plots = [rrb.TimeSeriesView(origin="plots/error", name="formation error (m)"),
                 rrb.TimeSeriesView(origin="plots/u", name="control input u"),
                 rrb.TimeSeriesView(origin="plots/trigger_interval", name="trigger interval (s)")]
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Spatial3DView(origin="world", name="swarm"),
                       rrb.Vertical(*plots, rrb.TextLogView(origin="events", name="broadcasts")),
                       column_shares=[3, 2]),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )


# ----------------------------------------------------------------------------- helpers

def _palette(n: int) -> np.ndarray:
    """(n, 3) uint8 colours, matplotlib's tab10 for up to 10 followers, then a hue wheel."""
    tab10 = np.array([[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
                      [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
                     dtype=np.uint8)
    if n <= 10:
        return tab10[:n]
    import colorsys

    return np.array([[int(255 * c) for c in colorsys.hsv_to_rgb(i / n, 0.75, 0.95)] for i in range(n)],
                    dtype=np.uint8)


def _rgba(rgb: np.ndarray, alpha: float) -> np.ndarray:
    out = np.empty(rgb.shape[:-1] + (4,), dtype=np.uint8)
    out[..., :3] = rgb
    out[..., 3] = int(round(255 * alpha))
    return out


def _time(ticks: np.ndarray, tick: float) -> rr.TimeColumn:
    """``sim_time`` from integer sample indices: an integer number of nanoseconds each."""
    tick_ns = int(round(tick * 1e9))
    return rr.TimeColumn(TIMELINE, duration=np.asarray(ticks, dtype=np.int64) * tick_ns * np.timedelta64(1, "ns"))


def _geometry_samples(k_total: int, stride: int) -> np.ndarray:
    idx = np.arange(0, k_total, max(1, int(stride)))
    if idx[-1] != k_total - 1:
        idx = np.append(idx, k_total - 1)
    return idx


def polygon_order(scenario: Scenario) -> np.ndarray:
    """Followers in formation-angle order (as the figures draw the polygon)."""
    from zenform.runtime.figures import _polygon_order

    return _polygon_order(scenario)


def _trails(positions: np.ndarray, window: int, segments: int) -> np.ndarray:
    """(S, 3) positions -> (S, segments, L + 1, 3): for each sample the last ``window``
    steps as ``segments`` consecutive strips, oldest first (the start is held at sample 0)."""
    seg = max(1, window // segments)
    window = seg * segments
    padded = np.concatenate([np.repeat(positions[:1], window, axis=0), positions], axis=0)
    win = np.lib.stride_tricks.sliding_window_view(padded, window + 1, axis=0)   # (S, 3, W+1)
    win = np.moveaxis(win, -1, 1)                                                  # (S, W+1, 3)
    strips = [win[:, q * seg: q * seg + seg + 1] for q in range(segments)]
    return np.ascontiguousarray(np.stack(strips, axis=1), dtype=np.float32)


def _fade(rgb: np.ndarray, segments: int) -> np.ndarray:
    """(segments, 4) colours from faint (oldest) to full (newest)."""
    out = []
    for q in range(segments):
        w = (q + 1) / segments
        mixed = (w * rgb.astype(float) + (1 - w) * 90.0).astype(np.uint8)
        out.append(_rgba(mixed, 0.25 + 0.75 * w))
    return np.stack(out)


def _arrow_rows(send_ticks: np.ndarray, senders: np.ndarray, scenario: Scenario,
                x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Arrows for the broadcasts (``send_ticks`` are sample indices k + 1, sorted, with
    their ``senders``): one row per distinct sample, each arrow from the sender to a
    listener, and an empty row at the next sample when nothing is sent then, so an arrow
    shows at the tick it was sent only. Returns (row samples, row lengths, origins,
    vectors, sender of each arrow)."""
    fan = [np.asarray(listeners(scenario, j), dtype=np.int64) for j in range(scenario.n_followers)]
    n_arrows = np.array([len(fan[j]) for j in senders], dtype=np.int64)
    src = np.repeat(senders, n_arrows)
    at = np.repeat(send_ticks, n_arrows)
    dst = np.concatenate([fan[j] for j in senders]) if len(senders) else np.zeros(0, np.int64)
    origins = x[at, src]
    vectors = x[at, dst] - origins
    rows, start = np.unique(send_ticks, return_index=True)
    per_row = np.add.reduceat(n_arrows, start) if len(start) else np.zeros(0, np.int64)
    clear = np.setdiff1d(rows + 1, rows)
    clear = clear[clear < x.shape[0]]
    all_rows = np.concatenate([rows, clear])
    lengths = np.concatenate([per_row, np.zeros(len(clear), np.int64)])
    order = np.argsort(all_rows, kind="stable")
    # arrows are grouped by row already (sorted by send tick); empty rows add none
    return all_rows[order], lengths[order], origins.astype(np.float32), vectors.astype(np.float32), src


# ----------------------------------------------------------------------------- replay

def log_run(stream: rr.RecordingStream, scenario: Scenario, result: SimResult, *,
            stride: int = DEFAULT_STRIDE, trail: float = DEFAULT_TRAIL, blueprint: bool = True) -> dict:
    """Write a whole run into ``stream`` in columns (one ``send_columns`` per entity).

    Returns counts of what was written: ``triggers`` (rows of ``events/triggers``, one per
    broadcast), ``geometry_samples``, ``samples``, ``entities`` (list of paths), ``swarm``.
    """
    tick = scenario.time.tick
    n, k_total = result.n_followers, len(result.t)
    swarm = swarm_mode(n)
    colors = _palette(n)
    entities: list[str] = []

    def send(path, indexes, columns):
        stream.send_columns(path, indexes=indexes, columns=columns)
        if path not in entities:
            entities.append(path)

    def static(path, archetype):
        stream.log(path, archetype, static=True)
        if path not in entities:
            entities.append(path)

    if blueprint:
        stream.send_blueprint(default_blueprint(n))
    static("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)

    # --- 3-D geometry, every stride-th sample
    idx = _geometry_samples(k_total, stride)
    t_geo = _time(idx, tick)
    x_geo = result.x[idx].astype(np.float32)                                   # (S, N, 3)
    x0_geo, _ = leader_trajectory(scenario.leader, result.t[idx])
    sigma_geo, _ = formation_trajectory(scenario.formation, result.t[idx])
    desired_geo = (x0_geo[:, None, :] + sigma_geo).astype(np.float32)
    s_count = len(idx)
    radius = float(max(0.02, 0.01 * np.ptp(result.x.reshape(-1, 3), axis=0).max()))

    static("world/leader", rr.Points3D.from_fields(colors=[[20, 20, 20]], radii=[radius * 1.3],
                                                   labels=["leader"]))
    send("world/leader", [t_geo], rr.Points3D.columns(positions=x0_geo.astype(np.float32)))
    static("world/leader/path", rr.LineStrips3D([x0_geo.astype(np.float32)], colors=[[60, 60, 60, 120]],
                                                radii=rr.Radius.ui_points(1.0)))

    window = max(TRAIL_SEGMENTS, int(round(trail / (tick * max(1, stride)))))
    step = max(1, window // 100)                       # at most ~100 points per trail
    order = polygon_order(scenario)
    if not swarm:
        for i in range(n):
            base = f"world/followers/{i}"
            static(base, rr.Points3D.from_fields(colors=[colors[i]], radii=[radius], labels=[f"follower {i}"]))
            send(base, [t_geo], rr.Points3D.columns(positions=x_geo[:, i]))
            strips = _trails(x_geo[:, i], window, TRAIL_SEGMENTS)
            if step > 1:
                strips = strips[:, :, ::step]
            fade = np.tile(_fade(colors[i], TRAIL_SEGMENTS), (s_count, 1))
            send(base + "/trail", [t_geo],
                 rr.LineStrips3D.columns(strips=strips.reshape(-1, *strips.shape[2:]), colors=fade)
                 .partition(np.full(s_count, TRAIL_SEGMENTS)))
            d = f"world/desired/{i}"
            static(d, rr.Points3D.from_fields(colors=[_rgba(colors[i], 0.5)], radii=[radius * 0.6]))
            send(d, [t_geo], rr.Points3D.columns(positions=desired_geo[:, i]))
    else:
        static("world/swarm", rr.Points3D.from_fields(colors=colors, radii=[radius],
                                                      labels=[str(i) for i in range(n)],
                                                      show_labels=False))
        send("world/swarm", [t_geo], rr.Points3D.columns(positions=x_geo.reshape(-1, 3)).partition(np.full(s_count, n)))
        strips = np.stack([_trails(x_geo[:, i], window, TRAIL_SEGMENTS) for i in range(n)], axis=1)
        if step > 1:
            strips = strips[:, :, :, ::step]
        fade = np.tile(np.concatenate([_fade(colors[i], TRAIL_SEGMENTS) for i in range(n)]), (s_count, 1))
        send("world/swarm/trail", [t_geo],
             rr.LineStrips3D.columns(strips=strips.reshape(-1, *strips.shape[3:]), colors=fade)
             .partition(np.full(s_count, n * TRAIL_SEGMENTS)))
        static("world/swarm_desired", rr.Points3D.from_fields(colors=_rgba(colors, 0.5), radii=[radius * 0.6]))
        send("world/swarm_desired", [t_geo],
             rr.Points3D.columns(positions=desired_geo.reshape(-1, 3)).partition(np.full(s_count, n)))

    closed = np.concatenate([order, order[:1]])
    poly = np.stack([x_geo[:, closed], desired_geo[:, closed]], axis=1)           # (S, 2, N+1, 3)
    static("world/formation", rr.LineStrips3D.from_fields(colors=[[200, 30, 30], [120, 120, 120, 110]],
                                                          labels=["formation", "desired formation"],
                                                          show_labels=False))
    send("world/formation", [t_geo],
         rr.LineStrips3D.columns(strips=poly.reshape(-1, n + 1, 3)).partition(np.full(s_count, 2)))

    # --- broadcasts: every one, at the sample it was sent (k + 1) with the state it carried
    agents = np.concatenate([np.full(len(k), i, dtype=np.int64) for i, k in enumerate(result.trigger_ticks)]
                            or [np.zeros(0, np.int64)])
    ticks = np.concatenate([np.asarray(k, dtype=np.int64) for k in result.trigger_ticks]
                           or [np.zeros(0, np.int64)])
    by_time = np.lexsort((agents, ticks))
    agents, ticks = agents[by_time], ticks[by_time]
    sent_at = ticks + 1                                                            # sample index
    triggers = int(len(ticks))
    groups = [("world/broadcasts", np.ones(len(agents), bool))] if swarm else \
        [(f"world/broadcasts/{j}", agents == j) for j in range(n) if listeners(scenario, j)]
    for path, mask in groups:
        if not mask.any():
            continue
        rows, lengths, origins, vectors, src = _arrow_rows(sent_at[mask], agents[mask], scenario, result.x)
        send(path, [_time(rows, tick)],
             rr.Arrows3D.columns(origins=origins, vectors=vectors, colors=_rgba(colors[src], 0.9),
                                 radii=np.full(len(src), -1.5, dtype=np.float32))   # ui points
             .partition(lengths))

    if triggers:
        fan = {j: listeners(scenario, j) for j in range(n)}
        text = [f"follower {j} broadcast to {fan[j]}" for j in agents.tolist()]
        send("events/triggers", [_time(sent_at, tick)],
             rr.TextLog.columns(text=text, color=colors[agents]))

    # --- time series, every sample
    t_all = _time(np.arange(k_total), tick)
    if not swarm:
        for name, series in (("error", result.error), ("u", result.u)):
            for i in range(n):
                path = f"plots/{name}/{i}"
                static(path, rr.SeriesLines(names=[f"{i} x", f"{i} y", f"{i} z"],
                                            colors=[colors[i], (colors[i] * 0.7).astype(np.uint8),
                                                    (colors[i] * 0.4).astype(np.uint8)], widths=[1.0]))
                send(path, [t_all], rr.Scalars.columns(scalars=series[:, i].reshape(-1)).partition(np.full(k_total, 3)))
        for i, k in enumerate(result.trigger_ticks):
            if len(k) == 0:
                continue
            k = np.asarray(k, dtype=np.int64)
            interval = np.diff(np.concatenate([[-1], k])) * tick
            path = f"plots/trigger_interval/{i}"
            static(path, rr.SeriesPoints(names=[f"follower {i}"], colors=[colors[i]], markers=["circle"],
                                         marker_sizes=[1.5]))
            send(path, [_time(k + 1, tick)], rr.Scalars.columns(scalars=interval))
    else:
        for name, series in (("error_norm", result.error), ("u_norm", result.u)):
            path = f"plots/{name}"
            static(path, rr.SeriesLines(names=[f"follower {i}" for i in range(n)], colors=colors, widths=[1.0]))
            norms = np.linalg.norm(series, axis=2)                                  # (K, N)
            send(path, [t_all], rr.Scalars.columns(scalars=norms.reshape(-1)).partition(np.full(k_total, n)))
        counts = np.bincount(sent_at, minlength=k_total)[:k_total].astype(np.float64)
        static("plots/broadcasts_per_tick", rr.SeriesLines(names=["broadcasts"], colors=[[40, 40, 40]]))
        send("plots/broadcasts_per_tick", [t_all], rr.Scalars.columns(scalars=counts))

    return {"triggers": triggers, "samples": k_total, "geometry_samples": s_count,
            "entities": entities, "swarm": swarm}


def replay_run(run_dir: str | Path, *, rrd: str | Path | None = None, spawn: bool = False,
               connect: str | None = None, stride: int = DEFAULT_STRIDE, trail: float = DEFAULT_TRAIL) -> dict:
    """Turn a finished run directory (either engine) into a recording: to the file ``rrd``,
    a spawned viewer or a viewer at ``connect``. Returns ``log_run``'s counts plus ``rrd``
    and ``recording_id``."""
    from zenform.agents.scenario import scenario_from_dict
    from zenform.runtime.rundir import load_run

    manifest, result = load_run(run_dir)
    scenario = scenario_from_dict(manifest["scenario"], source=str(Path(run_dir) / "manifest.json"))
    recording_id = recording_id_for(manifest)
    stream = open_stream(recording_id, rrd=rrd, spawn=spawn, connect=connect)
    stream.send_recording_name(f"{manifest.get('name', 'run')} ({manifest.get('engine', '?')})")
    counts = log_run(stream, scenario, result, stride=stride, trail=trail)
    stream.flush()
    if rrd is not None:
        stream.disconnect()
    return {**counts, "rrd": None if rrd is None else str(rrd), "recording_id": recording_id}


# ----------------------------------------------------------------------------- live

_warned: set[str] = set()


def _warn_once(key: str, exc: BaseException) -> None:
    if key not in _warned:
        _warned.add(key)
        warnings.warn(f"rerun logging failed ({key}): {type(exc).__name__}: {exc}; the run continues",
                      RuntimeWarning, stacklevel=3)


def new_trail(trail: float = DEFAULT_TRAIL, tick: float = 0.001, stride: int = DEFAULT_STRIDE) -> deque:
    """The ring buffer a live agent keeps for ``log_agent_tick``'s trail."""
    return deque(maxlen=max(2, int(round(trail / (tick * max(1, stride)))) + 1))


def log_agent_tick(stream: rr.RecordingStream, i: int, tick: int, x, desired, triggered: bool, *,
                   dt: float, error=None, u=None, leader=None, receivers: dict | None = None,
                   dropped: tuple[int, ...] = (), interval: float | None = None,
                   trail: deque | None = None, stride: int = DEFAULT_STRIDE, n: int | None = None) -> None:
    """One tick of follower ``i``, logged live by its own process (sample ``tick``, i.e.
    t = tick * dt; a broadcast at the end of tick k is logged with ``tick = k + 1``).

    Scalars every call; geometry every ``stride``-th tick; on ``triggered`` a TextLog row,
    an interval marker and arrows to ``receivers`` ({j: position of j}), those in
    ``dropped`` drawn grey. Non-strict: a logging failure warns once and never raises.
    """
    try:
        stream.set_time(TIMELINE, duration=np.timedelta64(int(tick) * int(round(dt * 1e9)), "ns"))
        swarm = n is not None and swarm_mode(n)
        if error is not None and not swarm:
            stream.log(f"plots/error/{i}", rr.Scalars(np.asarray(error, dtype=float)))
        if u is not None and not swarm:
            stream.log(f"plots/u/{i}", rr.Scalars(np.asarray(u, dtype=float)))
        x = np.asarray(x, dtype=np.float32)
        if trail is not None and tick % max(1, stride) == 0:
            trail.append(x)
        if tick % max(1, stride) == 0:
            base = f"world/followers/{i}"
            stream.log(base, rr.Points3D([x], labels=[f"follower {i}"]))
            stream.log(f"world/desired/{i}", rr.Points3D([np.asarray(desired, dtype=np.float32)]))
            if trail is not None and len(trail) > 1:
                stream.log(base + "/trail", rr.LineStrips3D([np.stack(trail)]))
            if leader is not None and i == 0:
                stream.log("world/leader", rr.Points3D([np.asarray(leader, dtype=np.float32)], labels=["leader"]))
        if triggered:
            stream.log("events/triggers", rr.TextLog(f"follower {i} broadcast to {sorted(receivers or {})}",
                                                     level="INFO"))
            if interval is not None and not swarm:
                stream.log(f"plots/trigger_interval/{i}", rr.Scalars(float(interval)))
            if receivers:
                js = sorted(receivers)
                targets = np.asarray([receivers[j] for j in js], dtype=np.float32)
                colors = [[150, 150, 150, 200] if j in dropped else [230, 120, 20, 230] for j in js]
                stream.log(f"world/broadcasts/{i}", rr.Arrows3D(origins=np.repeat([x], len(js), axis=0),
                                                                vectors=targets - x, colors=colors))
        elif receivers is not None:
            stream.log(f"world/broadcasts/{i}", rr.Arrows3D(vectors=np.zeros((0, 3), np.float32)))
    except Exception as exc:  # noqa: BLE001 - visualisation never stops a run
        _warn_once(f"follower {i}", exc)


# ----------------------------------------------------------------------------- live, per agent process

MERGE_TIMEOUT = 300.0


class AgentRecorder:
    """What one follower's process logs of a live distributed run, in small column batches.

    The agent already records its history (``agent._rec``, or ``agent.history()``), so the
    per-tick cost is a list append on a broadcast or a delivery; every ``flush_ticks`` ticks
    (and at the end) the samples since the last flush go out as ``send_columns``, the same
    entities ``log_run`` writes: ``world/followers/{i}`` (+ ``/trail``), ``world/desired/{i}``
    (every ``stride``-th sample), ``plots/error/{i}``, ``plots/u/{i}`` (every sample),
    ``plots/trigger_interval/{i}`` and a row of ``events/triggers`` per broadcast it sent, and,
    as the receiver, ``world/broadcasts/{j}/{i}``: an arrow from sender j's broadcast position to
    its own at the tick it was sent, grey and labelled "dropped" where the fault inbox dropped it.
    Non-strict: a failure warns once and logging stops; the run goes on unchanged.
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
        self.fan = sorted(listeners(scenario, self.i))
        self.done = 0                       # samples [0, done) are logged
        self.sent: list[int] = []           # ticks k of our broadcasts (sample k + 1)
        self.prev_sent = -1
        self.arrivals: list[tuple[int, int, np.ndarray, bool]] = []   # (sample, j, x_j, dropped)
        self.ok = True
        self.triggers_logged = 0
        self._guard(self._statics)

    # -- hooks called by the agent loop (cheap)
    def broadcast(self, k: int) -> None:
        self.sent.append(int(k))

    def received(self, j: int, sent_tick: int, position, dropped: bool) -> None:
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
            _warn_once(f"follower {self.i}", exc)
        self.stream = None

    # -- internals
    def _guard(self, fn, *args) -> None:
        try:
            fn(*args)
        except Exception as exc:  # noqa: BLE001 - visualisation never stops a run
            self.ok = False
            _warn_once(f"follower {self.i}", exc)

    def _statics(self) -> None:
        s, i, c = self.stream, self.i, self.color
        pos = np.asarray(self.scenario.followers.positions, dtype=float).reshape(-1, 3)
        self.radius = float(max(0.02, 0.02 * np.ptp(pos, axis=0).max()))
        s.log(f"world/followers/{i}", rr.Points3D.from_fields(colors=[c], radii=[self.radius],
                                                              labels=[f"follower {i}"]), static=True)
        s.log(f"world/desired/{i}", rr.Points3D.from_fields(colors=[_rgba(c, 0.5)], radii=[self.radius * 0.6]),
              static=True)
        for name in ("error", "u"):
            s.log(f"plots/{name}/{i}", rr.SeriesLines(names=[f"{i} x", f"{i} y", f"{i} z"],
                                                      colors=[c, (c * 0.7).astype(np.uint8), (c * 0.4).astype(np.uint8)],
                                                      widths=[1.0]), static=True)
        s.log(f"plots/trigger_interval/{i}", rr.SeriesPoints(names=[f"follower {i}"], colors=[c], markers=["circle"],
                                                             marker_sizes=[1.5]), static=True)

    def _flush(self, agent, upto: int, final: bool) -> None:
        """Log samples [done, upto] (the agent's record holds samples 0..upto)."""
        s, i, tick = self.stream, self.i, self.tick
        a, b = self.done, int(upto) + 1
        if b > a:
            rec = getattr(agent, "_rec", None) or agent.history()
            x = np.asarray(rec["x"], dtype=float)
            u = np.asarray(rec["u"], dtype=float)
            ks = np.arange(a, b)
            t = ks * tick
            x0, _ = leader_trajectory(self.scenario.leader, t)
            sigma, _ = formation_trajectory(self.scenario.formation, t)
            err = x[a:b] - x0 - sigma[:, i]
            s.send_columns(f"plots/error/{i}", indexes=[_time(ks, tick)],
                           columns=rr.Scalars.columns(scalars=err.reshape(-1)).partition(np.full(len(ks), 3)))
            s.send_columns(f"plots/u/{i}", indexes=[_time(ks, tick)],
                           columns=rr.Scalars.columns(scalars=u[a:b].reshape(-1)).partition(np.full(len(ks), 3)))
            geo = ks[ks % self.stride == 0]
            if final and self.n_ticks not in geo and a <= self.n_ticks < b:
                geo = np.append(geo, self.n_ticks)
            if len(geo):
                pts = x[geo].astype(np.float32)
                mine = (geo - a)
                s.send_columns(f"world/followers/{i}", indexes=[_time(geo, tick)],
                               columns=rr.Points3D.columns(positions=pts))
                s.send_columns(f"world/desired/{i}", indexes=[_time(geo, tick)],
                               columns=rr.Points3D.columns(positions=(x0[mine] + sigma[mine, i]).astype(np.float32)))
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
            self.done = b
            self._arrows(x, upto, final)
        self._triggers(upto)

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
        me = self.i
        for j, rows in by_sender.items():
            samples = np.array([r[0] for r in rows], dtype=np.int64)
            origins = np.stack([r[2] for r in rows]).astype(np.float32)
            vectors = (x[samples].astype(np.float32) - origins)
            dropped = np.array([r[3] for r in rows])
            colors = np.where(dropped[:, None], np.array([[150, 150, 150, 200]], np.uint8),
                              _rgba(_palette(self.n)[j], 0.9)[None, :]).astype(np.uint8)
            labels = np.where(dropped, "dropped", "")
            clear = np.setdiff1d(samples + 1, samples)
            clear = clear[clear <= self.n_ticks]
            all_rows = np.concatenate([samples, clear])
            lengths = np.concatenate([np.ones(len(samples), np.int64), np.zeros(len(clear), np.int64)])
            order = np.argsort(all_rows, kind="stable")
            self.stream.send_columns(
                f"world/broadcasts/{j}/{me}", indexes=[_time(all_rows[order], self.tick)],
                columns=rr.Arrows3D.columns(origins=origins, vectors=vectors, colors=colors,
                                            labels=labels.tolist(),
                                            radii=np.full(len(samples), -1.5, dtype=np.float32))
                .partition(lengths[order]))


def log_shared(stream, scenario, result=None, *, stride: int = DEFAULT_STRIDE, blueprint: bool = True) -> None:
    """The parts of a live run no single agent owns, logged by the launcher: the blueprint,
    the leader (``world/leader`` every ``stride``-th sample, ``world/leader/path``) before the
    run, and with ``result`` (after it) the formation polygon ``world/formation``, actual and
    desired. Non-strict."""
    try:
        n, tick = int(scenario.n_followers), float(scenario.time.tick)
        idx = _geometry_samples(int(scenario.n_ticks) + 1, stride)
        t = idx * tick
        x0, _ = leader_trajectory(scenario.leader, t)
        if result is None:
            if blueprint:
                stream.send_blueprint(default_blueprint(n))
            stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            stream.log("world/leader", rr.Points3D.from_fields(colors=[[20, 20, 20]], radii=[0.03],
                                                               labels=["leader"]), static=True)
            stream.send_columns("world/leader", indexes=[_time(idx, tick)],
                                columns=rr.Points3D.columns(positions=x0.astype(np.float32)))
            stream.log("world/leader/path", rr.LineStrips3D([x0.astype(np.float32)], colors=[[60, 60, 60, 120]],
                                                            radii=rr.Radius.ui_points(1.0)), static=True)
        else:
            sigma, _ = formation_trajectory(scenario.formation, t)
            desired = x0[:, None, :] + sigma
            order = polygon_order(scenario)
            closed = np.concatenate([order, order[:1]])
            poly = np.stack([result.x[idx][:, closed], desired[:, closed]], axis=1).astype(np.float32)
            stream.log("world/formation", rr.LineStrips3D.from_fields(
                colors=[[200, 30, 30], [120, 120, 120, 110]], labels=["formation", "desired formation"],
                show_labels=False), static=True)
            stream.send_columns("world/formation", indexes=[_time(idx, tick)],
                                columns=rr.LineStrips3D.columns(strips=poly.reshape(-1, n + 1, 3))
                                .partition(np.full(len(idx), 2)))
        stream.flush()
    except Exception as exc:  # noqa: BLE001
        _warn_once("launcher", exc)


def merge_rrd(parts: list[str | Path], out: str | Path, *, timeout: float = MERGE_TIMEOUT) -> None:
    """Merge the per-process ``.rrd`` parts into ``out`` with rerun's own ``rerun rrd merge``
    (run as ``python -m rerun_cli``; analytics are off, see ``analytics_off``). Raises
    ``RuntimeError`` with rerun's message on failure."""
    import subprocess

    parts = [str(p) for p in parts if Path(p).exists() and Path(p).stat().st_size > 0]
    if not parts:
        raise RuntimeError("no recording part was written")
    tmp = Path(out).with_name(f".{Path(out).name}.{os.getpid()}.tmp.rrd")
    cmd = [sys.executable, "-m", "rerun_cli", "rrd", "merge", "--continue-on-error", *parts, "-o", str(tmp)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "RUST_LOG": "warn"})
    if done.returncode != 0 or not tmp.exists():
        tmp.unlink(missing_ok=True)
        raise RuntimeError(f"rerun rrd merge failed ({done.returncode}): {done.stderr.strip()[-500:]}")
    os.replace(tmp, out)


__all__ = ["APPLICATION_ID", "AgentRecorder", "log_shared", "merge_rrd", "SWARM_THRESHOLD", "TIMELINE", "analytics_off", "default_blueprint",
           "log_agent_tick", "log_run", "new_trail", "open_stream",
           "recording_id_for", "replay_run"]
