"""Commands that look into run directories: show (one run at a glance), diff (two runs compared)."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated

import typer

from zenform.cli.common import errors_to_exit

RunArg = Annotated[Path, typer.Argument(help="A run directory (zenform sim / run).")]
EXIT_DIFFERENT = 1


# ----------------------------------------------------------------------------- plain-text tables

def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _grid(header: tuple, rows: list[tuple], *, show_header: bool) -> list[str]:
    from zenform.runtime.results.show import fmt_value

    text = [[fmt_value(v) for v in row] for row in rows]
    cols = list(zip(*([list(map(str, header))] if show_header else []) + text)) if text or show_header else []
    widths = [max(len(c) for c in col) for col in cols]
    nums = [all(_is_num(r[i]) or r[i] is None for r in rows) and any(_is_num(r[i]) for r in rows)
            for i in range(len(widths))]

    def line(cells):
        return "  " + "  ".join(c.rjust(w) if n else c.ljust(w) for c, w, n in zip(cells, widths, nums)).rstrip()

    out = [line(list(map(str, header)))] if show_header else []
    return out + [line(r) for r in text]


def render(table, width: int | None = None) -> list[str]:
    """A Table as aligned text lines, transposed when that is what fits the terminal."""
    from zenform.runtime.results.show import oriented

    width = width or shutil.get_terminal_size((100, 24)).columns
    table = oriented(table)
    kv = table.header in (("key", "value"), ("field", "value"), ("metric", "value"))
    lines = _grid(table.header, list(table.rows), show_header=not kv)
    if not kv and max(map(len, lines), default=0) > width and table.rows:
        flipped = list(zip(table.header, *table.rows))          # one line per column
        lines = _grid(flipped[0], flipped[1:], show_header=True)
    return [table.title] + lines


def _echo_tables(tables, prefix: str = "") -> None:
    for t in tables:
        t = type(t)(f"{prefix}{t.title}", t.header, t.rows)
        typer.echo("\n".join(render(t)) + "\n")


# ----------------------------------------------------------------------------- show

def show(run_dir: RunArg) -> None:
    """Show a run directory: scenario, metrics, traffic, faults.

    Plain-text tables of the scenario in brief (engine, followers, graph, duration, law,
    complete or not, wall time), metrics.json, traffic.json and the fault totals. Works on an
    incomplete run directory too (and says so).
    """
    from zenform.runtime.results.show import overview

    with errors_to_exit():
        o = overview(run_dir)
    _echo_tables([o.summary])
    for note in o.notes:
        typer.echo(f"note: {note}")
    if o.notes:
        typer.echo("")
    if o.metrics is not None:
        _echo_tables([o.metrics])
    _echo_tables(o.traffic, "traffic: ")
    _echo_tables(o.faults, "faults: ")


# ----------------------------------------------------------------------------- diff

def _shape(d, side: str):
    shape = getattr(d, f"shape_{side}")
    if shape is None:
        return "absent"
    return f"{shape[0]:,} events" if d.name == "triggers" else "x".join(map(str, shape))


def _first(d, tick: float | None) -> str:
    if d.first_tick is None:
        return "–"
    if tick and d.name != "triggers":
        return f"{d.first_tick} (t = {d.first_tick * tick:g} s)"
    return str(d.first_tick)


def _array_rows(result) -> list[tuple]:
    return [(d.name, "equal" if d.equal else "DIFFERS", _shape(d, "a"), _shape(d, "b"),
             d.n_differ, d.max_abs, _first(d, result.tick), d.note or None) for d in result.arrays]


def _trigger_line(t) -> str:
    side = lambda k: "none" if k is None else f"tick {k}"     # noqa: E731
    return (f"  follower {t.follower}: trigger #{t.index} is {side(t.tick_a)} in A, {side(t.tick_b)} in B "
            f"({t.count_a:,} and {t.count_b:,} triggers)")


def diff(run_a: RunArg, run_b: RunArg,
         tol: Annotated[float, typer.Option("--tol", min=0.0, help="Absolute tolerance on floats (default 0: "
                                                                  "bit for bit, NaN equal to NaN).")] = 0.0) -> None:
    """Compare two run directories' arrays and metrics.

    Which arrays of timeseries.npz and which metrics differ, by how much, and from which tick
    (per follower for the triggers). Exit 0 if identical, 1 if not, 2 for bad input. Is the
    distributed run equal to the reference? zenform diff RUN_FROM_SIM RUN_FROM_RUN
    """
    from zenform.runtime.results.diff import diff_runs
    from zenform.runtime.results.show import Table

    with errors_to_exit():
        r = diff_runs(run_a, run_b, tol=tol)
    typer.echo(f"A: {r.a} ({r.engines[0]})\nB: {r.b} ({r.engines[1]})\n")
    header = ("array", "status", "A", "B", "differing", "max |A-B|", "first differing tick", "note")
    typer.echo("\n".join(render(Table("arrays (time along the first axis)", header, tuple(_array_rows(r))))) + "\n")
    if r.triggers:
        typer.echo("first differing trigger per follower")
        typer.echo("\n".join(_trigger_line(t) for t in r.triggers) + "\n")
    if r.metrics:
        rows = tuple((m.key, m.a, m.b, m.abs_diff) for m in r.metrics)
        t = Table(f"metrics that differ ({len(r.metrics)} of {r.n_metrics})", ("metric", "A", "B", "|A-B|"), rows)
        typer.echo("\n".join(render(t)) + "\n")
    for note in r.code:
        typer.echo(f"code: {note}")
    if r.code:
        typer.echo("")
    how = "bit for bit" if tol == 0 else f"within {tol:g}"
    if r.identical:
        typer.echo(f"identical: {len(r.arrays)} arrays and {r.n_metrics} metrics equal {how}")
        return
    names = [d.name for d in r.arrays if not d.equal]
    typer.echo(f"different: {', '.join(names) or 'no array'}; {len(r.metrics)} metric(s) differ ({how})")
    raise typer.Exit(EXIT_DIFFERENT)


def register(app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    app.command()(show)
    app.command()(diff)
