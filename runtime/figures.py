"""Figures 2-7 of the paper, redrawn from a run (matplotlib, PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from zenform.agents.leader import leader_trajectory  # noqa: E402
from zenform.agents.scenario import Scenario  # noqa: E402
from zenform.runtime.result import SimResult  # noqa: E402

AXES = ("x", "y", "z")
DPI = 110


def _colors(n):
    cmap = plt.get_cmap("tab10" if n <= 10 else "viridis")
    return [cmap(i if n <= 10 else i / max(1, n - 1)) for i in range(n)]


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def fig_trajectories(scenario: Scenario, r: SimResult, path: Path) -> Path:
    """Figure 2: paths of the leader and followers, formations at three instants."""
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    x0, _ = leader_trajectory(scenario.leader, r.t)
    ax.plot(*x0.T, "k--", lw=1.2, label="leader")
    cols = _colors(r.n_followers)
    for i in range(r.n_followers):
        ax.plot(*r.x[:, i].T, color=cols[i], lw=1.0, label=f"follower {i}")
    order = _polygon_order(scenario)
    for idx, style, label in ((0, "r--", "initial"), (len(r.t) // 2, "g-", "middle"), (len(r.t) - 1, "b-", "final")):
        pts = r.x[idx, order]
        loop = np.vstack([pts, pts[:1]])
        ax.plot(*loop.T, style, lw=1.6, label=f"formation, {label} (t = {r.t[idx]:.1f} s)")
        ax.scatter(*x0[idx], color="k", s=12)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"Trajectories ({scenario.name})")
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)


def _polygon_order(scenario: Scenario) -> np.ndarray:
    """Followers in the order of their formation angle, so the polygon is drawn unbroken."""
    f = scenario.formation
    if f.shape == "rotating_polygon":
        return np.argsort(f.phases % (2 * np.pi))
    return np.argsort(np.arctan2(f.offsets[:, 1], f.offsets[:, 0]))


def _per_axis(r: SimResult, series: np.ndarray, title: str, ylabel: str, path: Path,
              t_max: float | None = None, zoom: float | None = None) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    cols = _colors(r.n_followers)
    mask = slice(None) if t_max is None else r.t <= t_max
    for c, ax in enumerate(axes):
        for i in range(r.n_followers):
            ax.plot(r.t[mask], series[mask, i, c], color=cols[i], lw=0.8, label=f"follower {i}")
        ax.set_ylabel(f"{ylabel} {AXES[c]}")
        ax.grid(alpha=0.3)
        if zoom is not None:
            inset = ax.inset_axes([0.55, 0.45, 0.42, 0.5])
            late = r.t >= zoom
            for i in range(r.n_followers):
                inset.plot(r.t[late], series[late, i, c], color=cols[i], lw=0.5)
            inset.set_title(f"t >= {zoom:g} s", fontsize=7)
            inset.tick_params(labelsize=6)
    axes[0].set_title(title)
    axes[0].legend(fontsize=7, ncol=min(4, r.n_followers), loc="upper left")
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def fig_triggers(scenario: Scenario, r: SimResult, path: Path, t_max: float = 20.0) -> Path:
    """Figure 6: trigger instants and the interval since the previous one, first 20 s."""
    n = r.n_followers
    shown = min(n, 8)
    fig, axes = plt.subplots(shown, 1, figsize=(8, 1.6 * shown + 1), sharex=True, squeeze=False)
    tick = scenario.time.tick
    for i in range(shown):
        ax = axes[i, 0]
        times = (r.trigger_ticks[i] + 1) * tick
        intervals = np.diff(np.concatenate([[0.0], times]))
        keep = times <= t_max
        ax.vlines(times[keep], tick / 2, intervals[keep], color=_colors(n)[i], lw=0.6)
        ax.plot(times[keep], intervals[keep], ".", ms=2, color=_colors(n)[i])
        ax.set_ylabel(f"agent {i}\ninterval (s)", fontsize=8)
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.text(0.99, 0.85, f"{int(keep.sum())} events, mean {intervals[keep].mean() if keep.any() else float('nan'):.4f} s",
                transform=ax.transAxes, ha="right", fontsize=7)
    axes[0, 0].set_title(f"Event-triggering instants and intervals, first {t_max:g} s")
    axes[-1, 0].set_xlabel("t (s)")
    return _save(fig, path)


def write_figures(folder: str | Path, scenario: Scenario, r: SimResult) -> list[Path]:
    """Figures 2-6 for one run."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    zoom = min(5.0, float(r.t[-1]) / 2)
    return [
        fig_trajectories(scenario, r, folder / "fig2_trajectories.png"),
        _per_axis(r, r.error, "Formation errors x_i - x_0 - sigma_i", "error", folder / "fig3_errors.png", zoom=zoom),
        _per_axis(r, r.w - r.w_hat, "Lumped-disturbance estimation errors W_i - W_hat_i", "W - W_hat",
                  folder / "fig4_disturbance_errors.png", zoom=zoom),
        _per_axis(r, r.u, "Control inputs u_i", "u", folder / "fig5_control.png", zoom=zoom),
        fig_triggers(scenario, r, folder / "fig6_triggers.png"),
    ]


def fig_comparison(runs: dict[str, SimResult], path: str | Path, t_max: float | None = None) -> Path:
    """Figure 7: formation-error norm per follower, one line per law."""
    first = next(iter(runs.values()))
    n = first.n_followers
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.7 * n + 1), sharex=True, squeeze=False)
    styles = {0: "b-", 1: "r-", 2: "g-"}
    for j, (label, r) in enumerate(runs.items()):
        mask = slice(None) if t_max is None else r.t <= t_max
        norm = np.linalg.norm(r.error, axis=2)
        for i in range(n):
            axes[i, 0].plot(r.t[mask], norm[mask, i], styles.get(j, "-"), lw=0.9, label=label)
    for i in range(n):
        axes[i, 0].set_ylabel(f"||e_{i}|| (m)", fontsize=8)
        axes[i, 0].set_yscale("log")
        axes[i, 0].grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("Formation error: fixed-time law against the finite-time comparator")
    axes[-1, 0].set_xlabel("t (s)")
    return _save(fig, Path(path))
