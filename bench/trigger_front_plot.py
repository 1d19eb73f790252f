"""The figure of ``bench/trigger_front.py``: late error against control-plane messages per
agent per second, one marker style per trigger family, periodic broadcast as a line, the
Pareto front, the budget's message rate and the paper's (its Table 4 count read as one
follower's, docs/paper-notes.md); one panel per network condition."""

from __future__ import annotations

from pathlib import Path

STYLE = {  # family: (colour, marker)
    "periodic": ("tab:red", "s"),
    "periodic + hold": ("tab:pink", "D"),
    "static": ("black", "*"),
    "static + check": ("tab:gray", "v"),
    "model": ("tab:blue", "o"),
    "model + check": ("tab:green", "^"),
    "dynamic (model basis)": ("tab:purple", "P"),
    "slope filtered": ("tab:olive", "<"),
    "slope virtual": ("tab:cyan", ">"),
    "slope smoothed": ("tab:brown", "h"),
    "model + late check": ("tab:orange", "x"),
}
TITLES = {"nominal": "no faults", "loss20": "20% loss (faults.loss = 0.2)",
          "delay10": "delay up to 10 ms (faults.tau_max = 0.01)"}
BUDGET_RATE = 2530 / 30 / 4      # the budget (2,530 in total), control-plane msgs per agent per s
PAPER_RATE = 1265 / 30           # Table 4's count, read as one follower's: msgs per agent per s


def _panel(ax, summary, pareto, legend: bool, highlight=None) -> None:
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    fams = sorted({s["family"] for s in summary}, key=list(STYLE).index)
    for fam in fams:
        pts = sorted((s for s in summary if s["family"] == fam and s["msgs"] and s["late"]),
                     key=lambda s: s["msgs"])
        colour, marker = STYLE[fam]
        ms = 9 if marker == "*" else 6
        if fam.startswith("periodic"):
            ax.plot([p["msgs"] for p in pts], [p["late"] for p in pts], ls="--", c=colour, lw=1, zorder=2)
        for settled in (True, False):     # hollow: some seed never settled inside 0.01 m
            sub = [p for p in pts if (p["conv"] is not None) == settled]
            ax.plot([p["msgs"] for p in sub], [p["late"] for p in sub], marker=marker, ls="none", c=colour,
                    mfc=colour if settled else "none", ms=ms, zorder=3, label=fam if settled or
                    all(p["conv"] is None for p in pts) else None)
        if fam == "periodic":
            for p in pts:
                ax.annotate(p["label"], (p["msgs"], p["late"]), xytext=(4, -10), textcoords="offset points",
                            fontsize=7, color=colour)
    for p in summary:
        if (p["family"], p["label"]) == highlight and p["msgs"]:
            ax.annotate("paper-economical.toml", (p["msgs"], p["late"]), xytext=(25, 30),
                        textcoords="offset points", fontsize=7, arrowprops={"arrowstyle": "->", "lw": 0.8})
    front = pareto(summary)
    ax.plot([p["msgs"] for p in front], [p["late"] for p in front], "-", c="k", lw=0.8, alpha=0.6,
            label="Pareto front", zorder=2)
    ax.axvline(BUDGET_RATE, c="tab:orange", ls=":", lw=1.2,
               label="budget (2,530 in 30 s in total,\n632.5 per follower)")
    ax.axvline(PAPER_RATE, c="tab:brown", ls="-.", lw=1.0, label="paper's Table 4 (1,265 per follower\nin 30 s)")
    ax.plot([], [], "o", c="gray", mfc="none", label="hollow: some seed not settled\nby the end (above 0.01 m)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(FixedLocator([10, 20, 50, 100, 200, 500]))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("control plane: broadcasts per agent per simulated second")
    ax.grid(alpha=0.3, which="both")
    if legend:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)


def plot_front(summaries: dict[str, list[dict]], out: str, pareto, highlight=None) -> None:
    """One panel per condition; the legend outside the axes, right of the last panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(summaries)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n + 2.6, 4.6), sharey=True, squeeze=False)
    for i, (ax, (cond, summary)) in enumerate(zip(axes[0], summaries.items())):
        _panel(ax, summary, pareto, legend=i == n - 1, highlight=highlight)
        seeds = max((s["seeds"] for s in summary), default=0)
        ax.set_title(f"{TITLES.get(cond, cond)}, mean of {seeds} seed(s)", fontsize=9)
    axes[0][0].set_ylabel("late error: mean |error|, last half of the run (m)")
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
