"""Table 4 of the paper (Section 5.2): the published metrics of both laws, and which runs to set beside it.

Only a run of the paper's own scenario compares with these numbers: another graph, formation or
follower count measures something else. A scenario says so with ``compare_with_paper = true``
(``Scenario.compare_with_paper``, in the manifest's resolved scenario); a manifest written before
that key existed falls back to the scenario's name (``paper`` or ``paper-...``). The paper's
triggering count and interval are read as one follower's (docs/paper-notes.md, "Table 4's unit"):
they sit beside the run's count per follower, and the run's total has no paper figure beside it.
"""

from __future__ import annotations

PER_FOLLOWER = "triggers_per_follower"
PAPER_TABLE4 = {  # Table 4 of the paper: fixed-time (proposed), finite-time (comparator)
    "convergence_time": (0.639, 1.262),
    "mean_abs_error_post": (0.000603, 0.000569),
    "max_abs_error_post": (0.002663, 0.002427),
    "control_variance_post": (4.959149, 4.852426),
    "mean_trigger_interval": (0.0238, 0.0123),
    PER_FOLLOWER: (1265, 1667),             # printed as "Total Triggering Count"
}
ROW_NAMES = {
    "convergence_time": "Convergence time (s)",
    "mean_abs_error_post": "Mean abs error after convergence (m)",
    "max_abs_error_post": "Max abs error after convergence (m)",
    "control_variance_post": "Control input variance after convergence",
    "mean_trigger_interval": "Mean triggering interval, per follower (s)",
    PER_FOLLOWER: "Triggering events per follower, mean (min-max)",
    "triggers_total": "Total triggering events, all followers",
}
#: the rows whose metric is in the unit of the law's error series
ERROR_ROWS = ("mean_abs_error_post", "max_abs_error_post")


def row_names(error_unit: str = "") -> dict[str, str]:
    """ROW_NAMES for a law whose error series is in ``error_unit`` ("": no unit); the
    paper's own table reads metres (``ROW_NAMES``)."""
    suffix = f" ({error_unit})" if error_unit else ""
    return {key: name.removesuffix(" (m)") + suffix if key in ERROR_ROWS else name for key, name in ROW_NAMES.items()}


LAW_COLUMNS = {"fixed_time": 0, "finite_time": 1}
LAW_LABELS = ("fixed-time law", "finite-time comparator")
UNIT_NOTE = ("The paper's triggering count and interval are read as one follower's: "
             "docs/paper-notes.md, \"Table 4's unit\".")


def compares_with_paper(manifest: dict) -> bool:
    """Whether a run directory's scenario is the paper's (or declares that it compares with it)."""
    resolved = manifest.get("scenario") or {}
    if "compare_with_paper" in resolved:
        return bool(resolved["compare_with_paper"])
    name = str(manifest.get("name") or resolved.get("name") or "")
    return name == "paper" or name.startswith("paper-")


def paper_column(law: str) -> int:
    """The column of Table 4 that a run of ``controller.law = law`` sits beside."""
    return LAW_COLUMNS.get(law, 0)


def follower_counts(metrics: dict) -> tuple[float, int, int] | None:
    """Broadcasts per follower from ``triggers_per_agent``: (mean, min, max); None without it."""
    counts = metrics.get("triggers_per_agent")
    if not counts:
        return None
    return sum(counts) / len(counts), min(counts), max(counts)


def follower_mean(metrics: dict) -> float | None:
    """The mean count of broadcasts per follower, or None."""
    counts = follower_counts(metrics)
    return None if counts is None else counts[0]


def per_follower_text(metrics: dict) -> str | None:
    """``14,457 (13,687-15,236)``: the mean count per follower and its range over the followers."""
    counts = follower_counts(metrics)
    if counts is None:
        return None
    mean, low, high = counts
    return f"{mean:,.0f} ({low:,}-{high:,})"


def row_value(metrics: dict, key: str):
    """The run's cell in a row of Table 4: the metric, or for the per-follower row its text."""
    return per_follower_text(metrics) if key == PER_FOLLOWER else metrics.get(key)


def paper_value(key: str, col: int):
    """The paper's cell in a row of Table 4 (None for a row the paper does not report)."""
    values = PAPER_TABLE4.get(key)
    return None if values is None else values[col]


def table4_rows(metrics: dict, law: str) -> list[list]:
    """Rows ``[name, this run, paper, this run / paper]`` for the law's column of Table 4."""
    col = paper_column(law)
    rows = []
    for key, name in ROW_NAMES.items():
        paper = paper_value(key, col)
        ours = follower_mean(metrics) if key == PER_FOLLOWER else metrics.get(key)
        number = isinstance(ours, (int, float)) and not isinstance(ours, bool)
        ratio = float(ours / paper) if number and paper else None
        rows.append([name, row_value(metrics, key), paper, ratio])
    return rows
