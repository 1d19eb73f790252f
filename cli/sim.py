"""Commands of the in-process reference engine: sim, compare, check, sweep."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Annotated

import typer

from zenform.cli.common import (
    FiguresOpt,
    OutOpt,
    OverwriteOpt,
    ProgressLine,
    ScenarioArg,
    SetOpt,
    StatusLine,
    TolOpt,
    errors_to_exit,
    faults_line,
    load,
    writable_target,
)
from zenform.runtime.studies.paper_table import (  # Table 4 lives in runtime/
    PAPER_TABLE4,
    ROW_NAMES,
    UNIT_NOTE,
    paper_value,
    row_value,
)


def _summary(path: Path, metrics: dict, traffic: dict | None = None) -> str:
    """One line: convergence, the control plane's broadcasts against periodic broadcasting,
    the mean interval between broadcasts (an in-process run has no clock plane: its count
    under a distributed clock is in traffic.json's ``planes``)."""
    conv = metrics["convergence_time"]
    conv_s = "not reached" if conv is None else f"{conv:.3f} s"
    control = ((traffic or {}).get("planes") or {}).get("control")
    if isinstance(control, dict) and "messages" in control:
        share = control.get("of_periodic")
        plane = f"control plane: {control['messages']:,} state messages" + (
            f" ({share:.1%} of periodic)" if share is not None else "")
    else:
        plane = (f"control plane: {metrics['triggers_total']:,} broadcasts "
                 f"({metrics['triggers_total'] / max(1, metrics['periodic_broadcasts']):.1%} of periodic)")
    return (f"{path}: convergence {conv_s}, {plane}, "
            f"mean interval {metrics['mean_trigger_interval'] or float('nan'):.4f} s")


def sim(scenario: ScenarioArg, set_: SetOpt = None, out: OutOpt = None, tol: TolOpt = 0.01,
        figures: FiguresOpt = True, overwrite: OverwriteOpt = False) -> None:
    """Run the in-process reference engine into a run directory.

    Writes manifest.json, metrics.json, timeseries.npz, traffic.json and figures/.
    """
    from zenform.api import simulate

    with errors_to_exit():
        sc = load(scenario, set_)
        run = simulate(sc, engine="sim", out=out, tol=tol, figures=figures, overwrite=overwrite,
                       progress=ProgressLine(sc.time.tick, "sim "), status=StatusLine("sim: "))
    typer.echo(_summary(run.path, run.metrics, run.traffic))
    if sc.faults.active:                  # the fault totals simulate_to_dir merged into traffic.json
        typer.echo(faults_line(run.traffic or {}))


def compare(scenario: ScenarioArg, set_: SetOpt = None, out: OutOpt = None, tol: TolOpt = 0.01,
            observer: Annotated[str, typer.Option(help="Observer of the comparator: fixed_time (the paper's "
                                                   "'same meaning') or finite_time (Remark 3).")] = "fixed_time",
            overwrite: OverwriteOpt = False) -> None:
    """Run both laws of Section 5.2 and print Table 4.

    The fixed-time law and the finite-time comparator, each into its own run directory,
    with table4.md, comparison.json and fig7_comparison.png beside them.
    """
    from zenform.runtime.figures.draw import fig_comparison
    from zenform.runtime.results.rundir import default_run_dir, load_manifest_and_result
    from zenform.runtime.studies.jobs import simulate_to_dir

    with errors_to_exit():
        base = list(set_ or [])
        fixed = load(scenario, base + ["controller.law=fixed_time"])
        finite = load(scenario, base + ["controller.law=finite_time", f"controller.observer={observer}"])
        root = Path(out) if out else default_run_dir(fixed, "compare")
        results = {}
        for label, sc in (("fixed_time", fixed), ("finite_time", finite)):
            path, metrics = simulate_to_dir(scenario=sc, out=root / label, tol=tol, overwrite=overwrite,
                                            progress=ProgressLine(sc.time.tick, f"{label} "))
            results[label] = (path, metrics)
        runs = {f"{label.replace('_', '-')} law": load_manifest_and_result(p)[1]
                for label, (p, _) in results.items()}
        fig_comparison(runs, root / "fig7_comparison.png", tol=tol)
        table = table4(results["fixed_time"][1], results["finite_time"][1])
        (root / "table4.md").write_text(f"{table}\n\n{UNIT_NOTE}\n")
        (root / "comparison.json").write_text(json.dumps(
            {label: m for label, (_, m) in results.items()} | {"paper": PAPER_TABLE4}, indent=2))
    typer.echo(table)
    typer.echo(f"\n{UNIT_NOTE}")
    typer.echo(f"\nrun directories, table4.md and fig7_comparison.png in {root}")


def table4(fixed: dict, finite: dict) -> str:
    """Table 4 as markdown: ours beside the paper's, both laws; the count per follower (mean and
    range) beside the total over all followers, the paper's count in the per-follower row."""
    lines = ["| metric | fixed-time (ours) | fixed-time (paper) | finite-time (ours) | finite-time (paper) |",
             "|---|---|---|---|---|"]

    def fmt(v):
        if v is None:
            return "-"
        if isinstance(v, str):
            return v
        return f"{v:d}" if isinstance(v, int) else f"{v:.6g}"

    for key, name in ROW_NAMES.items():
        cells = (row_value(fixed, key), paper_value(key, 0), row_value(finite, key), paper_value(key, 1))
        lines.append(f"| {name} | " + " | ".join(map(fmt, cells)) + " |")
    return "\n".join(lines)


def check(scenario: ScenarioArg, set_: SetOpt = None,
          as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False) -> None:
    """Print the paper's bounds and which gain conditions hold.

    For the scenario's gains: the settling bounds, the minimum inter-event time, the
    ultimate error bound and each gain condition (what it needs, the value here).
    """
    from zenform.agents.bounds import check as check_bounds

    with errors_to_exit():
        sc = load(scenario, set_)
        r = check_bounds(sc)
    if as_json:
        r = dict(r, conditions=[c.__dict__ for c in r["conditions"]])
        typer.echo(json.dumps(r, indent=2))
        return
    typer.echo(f"Observer settling bound T_do (Lemma 1):        {r['T_do']:.4f} s  "
               f"(the paper prints 1/(mu1(1-p)) + 1/(mu2(q-1)) = {r['T_do_as_printed']:.4f} s, a factor 2 short)")
    typer.echo(f"Convergence bound T_max (Theorem 1):           {r['T_max']:.4f} s  "
               f"(muV2 with N^((1-q)/2) 2^((1-q)/2); without that factor {r['T_max_without_N_factor']:.4f} s; "
               f"the paper quotes {r['T_max_paper_quotes']:g} s)")
    typer.echo(f"Minimum inter-event time (Theorem 2):          {r['zeno_bound']:.4f} s  "
               f"(L_x = {r['L_x']:.4f} m/s, L_v = {r['L_v']:.4f} m/s^2 of the desired motion)")
    bounds = ", ".join(f"{b:g}" for b in r["ultimate_error_bound"])
    typer.echo(f"Ultimate bound on ||e1_i|| (n sum_j a_ij eps1): {bounds}")
    ok = "holds" if r["h_minus_tau_max"] > 0 else "FAILS"
    typer.echo(f"Delay bound tau_max (faults.delay_ticks, tau_max): {r['tau_max']:.4f} s  (Section 6)")
    typer.echo(f"Convergence within T_max + tau_max:            {r['T_plus_tau_max']:.4f} s")
    typer.echo(f"Inter-event bound h - tau_max > 0:             {r['h_minus_tau_max']:.4f} s  {ok}  "
               f"(h = {r['zeno_bound_compensated']:.4f} s with the thresholds in use)")
    typer.echo("Gain conditions:")
    for c in r["conditions"]:
        mark = {True: "holds  ", False: "FAILS  ", None: "unknown"}[c.holds]
        typer.echo(f"  {mark} {c.name}: {condition_text(c.detail)}")


_CONDITION = re.compile(r"^(?P<lhs>.+?) = (?P<value>\S+) (?P<op>>=|<=|>|<) (?P<rhs>\S+)$")


def condition_text(detail: str) -> str:
    """``EXPR = VALUE OP BOUND`` (how bounds.py states a condition) as what it requires and
    what the value is: ``needs EXPR OP BOUND; here it is VALUE``, which reads right whether
    it holds or fails. Any other wording is kept."""
    m = _CONDITION.match(detail)
    if m is None:
        return detail
    return f"needs {m['lhs']} {m['op']} {m['rhs']}; here it is {m['value']}"


def sweep(scenario: ScenarioArg,
          vary: Annotated[list[str], typer.Option(
              "--vary", metavar="KEY=V1,V2",
              help="A key and its values, e.g. trigger.eps_x=0.01,0.05 (repeatable: the grid is their product).")],
          set_: SetOpt = None,
          seeds: Annotated[int, typer.Option(help="Seeds per grid point (spread over seeds).", min=1)] = 1,
          out: Annotated[Path | None, typer.Option(
              "--out", "-o", metavar="DIR", help="Sweep folder (default runs/sweep-<keys>).")] = None,
          tol: TolOpt = 0.01,
          workers: Annotated[int | None, typer.Option(
              help="Parallel processes (default: cores; 1 with --distributed); without --cluster.", min=1)] = None,
          distributed: Annotated[bool, typer.Option(
              "--distributed",
              help="Run every point through the real runtime (router, coordinator, one process per follower).")
          ] = False,
          keep_runs: Annotated[bool, typer.Option(
              "--keep-runs", help="Keep each point's run directory in DIR/runs/ (for zenform replay, report).")
          ] = False,
          overwrite: Annotated[bool, typer.Option(
              "--overwrite", help="Replace an earlier sweep in --out (its tables, plot, report and runs).")] = False,
          cluster: Annotated[str | None, typer.Option(
              "--cluster", metavar="local|tcp://HOST:PORT",
              help="Run the points on Dask: 'local' (a cluster on this machine) or a running scheduler.")] = None,
          retry_failed: Annotated[bool, typer.Option(
              "--retry-failed", help="Run again the points the table holds as failed.")] = False,
          ) -> None:
    """Run a grid of scenarios; write a table and a plot.

    The points run in parallel processes or on a Dask cluster (--cluster); each finished
    point lands in the Parquet table DIR/sweep.parquet at once, and the same command again
    runs only the points it lacks. From the table: sweep.csv, sweep.md, sweep.json and
    sweep.png (and with --keep-runs a run directory per point under runs/). docs/sweeps.md.
    """
    import sys

    from zenform.api import sweep as run_grid
    from zenform.runtime.studies.sweep import RUNS

    tty = sys.stderr.isatty()

    def progress(p):
        end = "\n" if p.done == p.total and p.running == 0 else ""
        sys.stderr.write(f"\rsweep: {p.text()}\033[K{end}" if tty else f"sweep: {p.text()}\n")
        sys.stderr.flush()

    folder = out or Path("runs") / ("sweep-" + "-".join(v.split("=")[0].split(".")[-1] for v in vary))
    writable_target(folder, "--out", is_file=False)
    with errors_to_exit():
        run_grid(scenario, vary=vary, overrides=set_, seeds=seeds, out=folder, tol=tol, workers=workers,
                 distributed=distributed, keep_runs=keep_runs, overwrite=overwrite, retry_failed=retry_failed,
                 cluster=cluster, progress=progress)
    typer.echo((folder / "sweep.md").read_text())
    kept = f", a run directory per point in {folder / RUNS}" if keep_runs else ""
    typer.echo(f"sweep.parquet, sweep.csv, sweep.md, sweep.png in {folder}{kept}")
