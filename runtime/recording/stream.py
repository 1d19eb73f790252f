"""Rerun streams for zenform: ids, the default blueprint, merging per-process parts.

Every recording has application id ``zenform`` and the run's id as recording id, so several
processes opening the same ids write into one recording; everything is on the ``sim_time``
timeline. Visualisation never stops a run: failures go through ``warn_once``.
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

from zenform.runtime.recording.analytics import analytics_off

analytics_off()                    # before rerun is imported, in every process that records

import rerun as rr  # noqa: E402
import rerun.blueprint as rrb  # noqa: E402

SWARM_THRESHOLD = 16
TIMELINE = "sim_time"
APPLICATION_ID = "zenform"
DEFAULT_STRIDE = 10          # 3-D geometry every 10th tick (10 ms at the paper's 1 ms tick)
DEFAULT_TRAIL = 2.0          # seconds of trail behind each follower
TRAIL_SEGMENTS = 4           # the trail fades in this many steps
MERGE_TIMEOUT = 300.0        # s: ``rerun rrd merge`` of the per-process parts

#: the paper's plot views: (origin, title), one list per mode
PAPER_VIEWS = [("plots/error", "formation error (m)"), ("plots/u", "control input u"),
               ("plots/trigger_interval", "trigger interval (s)")]
PAPER_SWARM_VIEWS = [("plots/error_norm", "||error|| (m)"), ("plots/u_norm", "||u||"),
                     ("plots/broadcasts_per_tick", "broadcasts per tick")]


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


def default_blueprint(n: int, views: list[tuple[str, str]] | None = None, *,
                      spatial: bool = True) -> rrb.Blueprint:
    """3-D view on the left (when ``spatial``); the time-series ``views`` ((origin, title),
    the paper's by default) and the event log on the right."""
    if views is None:
        views = PAPER_SWARM_VIEWS if swarm_mode(n) else PAPER_VIEWS
    plots = [rrb.TimeSeriesView(origin=origin, name=title) for origin, title in views]
    right = rrb.Vertical(*plots, rrb.TextLogView(origin="events", name="broadcasts"))
    body = (rrb.Horizontal(rrb.Spatial3DView(origin="world", name="swarm"), right, column_shares=[3, 2])
            if spatial else right)
    return rrb.Blueprint(body, rrb.TimePanel(timeline=TIMELINE), collapse_panels=False)


_warned: set[str] = set()


def warn_once(key: str, exc: BaseException) -> None:
    """One RuntimeWarning per ``key`` (a follower, the launcher): the run goes on."""
    if key not in _warned:
        _warned.add(key)
        warnings.warn(f"rerun logging failed ({key}): {type(exc).__name__}: {exc}; the run continues",
                      RuntimeWarning, stacklevel=3)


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
