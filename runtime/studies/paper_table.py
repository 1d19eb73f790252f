"""Table 4 of the paper (Section 5.2): the published metrics of both laws, and which runs to set beside it.

Only a run of the paper's own scenario compares with these numbers: another graph, formation or
follower count measures something else. A scenario says so with ``compare_with_paper = true``
(``Scenario.compare_with_paper``, in the manifest's resolved scenario); a manifest written before
that key existed falls back to the scenario's name (``paper`` or ``paper-...``).
"""

from __future__ import annotations

PAPER_TABLE4 = {  # Table 4 of the paper: fixed-time (proposed), finite-time (comparator)
    "convergence_time": (0.639, 1.262),
    "mean_abs_error_post": (0.000603, 0.000569),
    "max_abs_error_post": (0.002663, 0.002427),
    "control_variance_post": (4.959149, 4.852426),
    "mean_trigger_interval": (0.0238, 0.0123),
    "triggers_total": (1265, 1667),
}
ROW_NAMES = {
    "convergence_time": "Convergence time (s)",
    "mean_abs_error_post": "Mean abs error after convergence (m)",
    "max_abs_error_post": "Max abs error after convergence (m)",
    "control_variance_post": "Control input variance after convergence",
    "mean_trigger_interval": "Mean triggering interval (s)",
    "triggers_total": "Total triggering events",
}
LAW_COLUMNS = {"fixed_time": 0, "finite_time": 1}
LAW_LABELS = ("fixed-time law", "finite-time comparator")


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


def table4_rows(metrics: dict, law: str) -> list[list]:
    """Rows ``[name, this run, paper, this run / paper]`` for the law's column of Table 4."""
    col = paper_column(law)
    rows = []
    for key, name in ROW_NAMES.items():
        ours, paper = metrics.get(key), PAPER_TABLE4[key][col]
        ratio = ours / paper if isinstance(ours, (int, float)) and not isinstance(ours, bool) and paper else None
        rows.append([name, ours, paper, None if ratio is None else float(ratio)])
    return rows
