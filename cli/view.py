"""Commands that show runs: replay (rerun recording), report (HTML page)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from zenform.cli.common import EXIT_INPUT, errors_to_exit, fail, writable_target

RunDirArg = Annotated[Path, typer.Argument(
    metavar="RUN_DIR", help="A finished run directory (zenform sim or run, or a sweep point kept by --keep-runs).")]
FolderArg = Annotated[Path, typer.Argument(
    metavar="FOLDER", help="A run directory, or a compare or sweep folder.")]


def _check_run_dir(run_dir: Path) -> None:
    manifest = run_dir / "manifest.json"
    if not manifest.exists():
        fail(f"{run_dir}: not a run directory (no manifest.json)", EXIT_INPUT)
    import json

    m = json.loads(manifest.read_text())
    if not m.get("complete"):
        why = f": {m['error']}" if m.get("error") else ""
        fail(f"{run_dir}: the run is incomplete{why}; nothing to replay", EXIT_INPUT)
    if not (run_dir / "timeseries.npz").exists():
        fail(f"{run_dir}: no timeseries.npz", EXIT_INPUT)


def replay(run_dir: RunDirArg,
           rrd: Annotated[Path | None, typer.Option(
               "--rrd",
               help="Write the recording to this .rrd file (default RUN_DIR/recording.rrd unless --spawn/--connect).")
           ] = None,
           spawn: Annotated[bool, typer.Option("--spawn", help="Spawn a rerun viewer and stream to it.")] = False,
           connect: Annotated[str | None, typer.Option(
               "--connect", help="Stream to an open viewer, e.g. rerun+http://127.0.0.1:9876/proxy.")] = None,
           stride: Annotated[int, typer.Option(help="3-D geometry every STRIDE-th tick (every broadcast is kept).",
                                               min=1)] = 10,
           trail: Annotated[float, typer.Option(help="Seconds of trail behind each follower.", min=0.0)] = 2.0) -> None:
    """Turn a run directory into a rerun recording.

    A finished run directory (zenform sim or run, or a point kept by zenform sweep
    --keep-runs) on the sim_time timeline: an .rrd file, a spawned viewer or an open one.
    """
    _check_run_dir(run_dir)
    if sum([rrd is not None, spawn, connect is not None]) > 1:
        fail("choose one of --rrd, --spawn, --connect", EXIT_INPUT)
    if rrd is None and not spawn and connect is None:
        rrd = run_dir / "recording.rrd"
    if rrd is not None:
        writable_target(rrd, "--rrd", is_file=True)
    t0 = time.perf_counter()
    with errors_to_exit():
        from zenform.runtime.recording import replay_run

        out = replay_run(run_dir, rrd=rrd, spawn=spawn, connect=connect,
                         stride=stride, trail=trail)
    wall = time.perf_counter() - t0
    where = out["rrd"] or ("the spawned viewer" if spawn else connect)
    typer.echo(f"{run_dir}: {out['samples']} samples, {out['triggers']} broadcasts, "
               f"{len(out['entities'])} entities{' (swarm batched)' if out['swarm'] else ''} "
               f"-> {where} in {wall:.2f} s")
    if out["rrd"]:
        typer.echo(f"view it with: rerun {out['rrd']}")


def report(run_dir: FolderArg,
           out: Annotated[Path | None, typer.Option(
               "--out", "-o", metavar="FILE", help="HTML file (default FOLDER/report.html).")] = None) -> None:
    """Write a self-contained HTML page for a run.

    Metrics, traffic, figures and the resolved scenario of a run directory (or of a
    compare or sweep folder) in one file.
    """
    if not run_dir.is_dir():
        fail(f"{run_dir}: not a folder", EXIT_INPUT)
    writable_target(out if out is not None else run_dir / "report.html", "--out", is_file=True)
    with errors_to_exit():
        from zenform.runtime.studies.report import write_report

        path = write_report(run_dir, out)
    typer.echo(f"report: {path}")


def register(app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    app.command()(replay)
    app.command()(report)
