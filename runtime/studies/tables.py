"""The tables and the plot a sweep derives from its results: ``sweep.csv``, ``sweep.md``
(mean and spread over seeds per grid point) and ``sweep.png``; a row's ``status``."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from zenform.agents.scenario import parse_override

METRIC_COLUMNS = ("convergence_time", "mean_abs_error_post", "max_abs_error_post",
                  "control_variance_post", "mean_trigger_interval", "min_trigger_interval",
                  "triggers_total", "triggers_per_follower", "broadcasts_per_second", "broadcasts_per_tick_post",
                  "mean_abs_error_late", "state_messages_dropped", "state_messages_delayed",
                  "clock_messages_per_second")
#: what a sweep writes into its folder (``prepare_folder`` clears exactly these)
CONVERGED, NOT_CONVERGED, FAILED = "converged", "did not converge", "failed"


def status(row: dict) -> str:
    """``failed`` (the run raised), ``did not converge`` (it ended above the tolerance) or
    ``converged``."""
    if row["error"]:
        return FAILED
    return NOT_CONVERGED if row["convergence_time"] is None else CONVERGED


def _window_text(window) -> str:
    return "-" if not window else f"{window[0]:g}-{window[1]:g} s"


def late_header(summary: list[dict], unit: str = " (m)") -> tuple[str, bool]:
    """The late-error column's name (``unit``: the error's, as `` (UNIT)`` or empty), with its
    window when every point shares one; and whether the windows differ (then each row gives
    its own)."""
    windows = {tuple(s["late_window"]) for s in summary if s["late_window"]}
    if len(windows) == 1:
        (t0, t1), = windows
        return f"mean abs error, t = {t0:g}-{t1:g} s{unit}", False
    return f"mean abs error late{unit}", len(windows) > 1


def write_table(out: Path, rows: list[dict], keys: list[str], unit: str = " (m)") -> None:
    """``sweep.csv`` (every row) and ``sweep.md`` (per grid point); ``unit``: the law's error
    unit as `` (UNIT)`` (``metrics.Presentation.suffix``), empty for a law without one."""
    cols = (keys + ["seed", "status"] + list(METRIC_COLUMNS)
            + ["late_window", "max_refine", "wall_s", "run_dir", "error"])
    with open(out / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(dict(r, late_window=_window_text(r.get("late_window")).removesuffix(" s")
                         if r.get("late_window") else "") for r in rows)
    summary = summarise(rows, keys)
    late, per_row = late_header(summary, unit)
    names = keys + ["runs", "convergence time (s)", f"mean abs error post{unit}", late]
    names += ["late window"] if per_row else []
    names += ["control plane: broadcasts", "broadcasts per follower", "control plane: broadcasts per s",
              "clock plane: msgs per s", "dropped", "delayed", NOT_CONVERGED, FAILED]
    lines = ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]
    for s in summary:
        cells = [str(s[k]) for k in keys] + [
            str(s["runs"]), _pm(s["convergence_time"]), _pm(s["mean_abs_error_post"], "{:.2e}"),
            _pm(s["mean_abs_error_late"], "{:.2e}")]
        cells += [_window_text(s["late_window"])] if per_row else []
        cells += [_pm(s["triggers_total"], "{:.0f}"), _pm(s["triggers_per_follower"], "{:.0f}"),
                  _pm(s["broadcasts_per_second"], "{:.0f}"), _pm(s["clock_messages_per_second"], "{:.0f}"),
                  _pm(s["state_messages_dropped"], "{:.0f}"),
                  _pm(s["state_messages_delayed"], "{:.0f}"), str(s[NOT_CONVERGED]), str(s[FAILED])]
        lines.append("| " + " | ".join(cells) + " |")
    (out / "sweep.md").write_text("\n".join(lines) + "\n")


def _pm(stat, fmt="{:.4f}"):
    if stat is None:
        return "-"
    mean, sd = stat
    return fmt.format(mean) + (f" ± {fmt.format(sd)}" if sd > 0 else "")


def summarise(rows: list[dict], keys: list[str]) -> list[dict]:
    """Mean and spread over seeds for each grid point; how many runs did not converge and
    how many failed; the late window when the point's runs share one."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    out = []
    for combo, rs in groups.items():
        s = dict(zip(keys, combo))
        s["runs"] = len(rs)
        s[NOT_CONVERGED] = sum(1 for r in rs if status(r) == NOT_CONVERGED)
        s[FAILED] = sum(1 for r in rs if status(r) == FAILED)
        windows = {tuple(r["late_window"]) for r in rs if r.get("late_window")}
        s["late_window"] = list(windows.pop()) if len(windows) == 1 else None
        for m in METRIC_COLUMNS:
            vals = [r[m] for r in rs if r.get(m) is not None and r.get(m) == r.get(m)]
            s[m] = (float(np.mean(vals)), float(np.std(vals))) if vals else None
        out.append(s)
    return out


def _as_number(v):
    try:
        return float(parse_override(f"v={v}")[1])
    except (TypeError, ValueError):
        return None


def plot_sweep(path: Path, rows: list[dict], keys: list[str], unit: str = " (m)") -> None:
    """Convergence time and trigger count against the first varied key, one line per
    combination of the others, with the spread over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = summarise(rows, keys)
    xkey, others = keys[0], keys[1:]
    panels = ("convergence_time", "mean_abs_error_late", "broadcasts_per_second")
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), sharex=True)
    lines: dict[tuple, list[dict]] = {}
    for s in summary:
        lines.setdefault(tuple(s[k] for k in others), []).append(s)
    numeric = all(_as_number(s[xkey]) is not None for s in summary)
    for label, ss in lines.items():
        xs = [(_as_number(s[xkey]) if numeric else str(s[xkey])) for s in ss]
        name = ", ".join(f"{k}={v}" for k, v in zip(others, label)) or "all"
        for ax, metric in zip(axes, panels):
            for x in (x for x, s in zip(xs, ss) if s[metric] is None):   # failed or did not converge
                ax.axvline(x, color="red", alpha=0.2)
            pts = [(x, s[metric]) for x, s in zip(xs, ss) if s[metric] is not None]
            if not pts:
                continue
            px, stat = zip(*pts)
            ax.errorbar(px, [m for m, _ in stat], yerr=[sd for _, sd in stat], marker="o", capsize=3, label=name)
    axes[0].set_ylabel("convergence time (s)")
    if all(s["convergence_time"] is None for s in summary):
        axes[0].text(0.5, 0.5, "no point converged\n(within the tolerance, by the end of the run)",
                     transform=axes[0].transAxes, ha="center", va="center", color="red")
    late, _ = late_header(summary, unit)
    axes[1].set_ylabel(late.replace("mean abs error", "mean |error|").replace(" late", ", last half of the run"))
    axes[1].set_yscale("log")
    axes[2].set_ylabel("control plane: broadcasts per simulated s")
    for ax in axes:
        ax.set_xlabel(xkey)
        if numeric:
            vals = [_as_number(s[xkey]) for s in summary]
            if min(vals) > 0 and max(vals) / min(vals) >= 10:
                ax.set_xscale("log")
            if len(set(vals)) <= 8:                      # the grid's own values, not 0.0195 0.0200...
                ax.set_xticks(sorted(set(vals)), [f"{v:g}" for v in sorted(set(vals))])
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(f"Sweep over {', '.join(keys)} (mean ± sd over seeds; red: failed or did not converge)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
