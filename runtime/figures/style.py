"""The look every figure shares: Agg backend, resolution, one colour and line style per follower."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

DPI = 110
#: zlib level of the PNGs: 3 encodes in about 60% of the time of PIL's default 6, for files
#: 2-5% larger (measured on the paper's figures)
PNG_COMPRESS = 3
#: cycled with the colours, so followers differ in grey-scale print too
LINESTYLES = ("-", (0, (5, 2)), (0, (5, 1.5, 1, 1.5)), (0, (1.2, 1.2)), (0, (8, 2, 1, 2, 1, 2)))
HATCHES = ("", "////", "....", "xxxx", "\\\\\\\\")
TIME_LABEL = "t (s)"


def colours(n: int) -> list:
    cmap = plt.get_cmap("tab10" if n <= 10 else "viridis")
    return [cmap(i if n <= 10 else i / max(1, n - 1)) for i in range(n)]


def follower_styles(n: int) -> list[dict]:
    """Keyword arguments for follower i's line: a distinct colour and line style."""
    return [dict(color=c, linestyle=LINESTYLES[i % len(LINESTYLES)]) for i, c in enumerate(colours(n))]


def follower_handles(n: int, labels: list[str] | None = None, lw: float = 1.4) -> list[Line2D]:
    labels = labels or [f"follower {i}" for i in range(n)]
    return [Line2D([], [], lw=lw, label=labels[i], **s) for i, s in enumerate(follower_styles(n))]


def figure(width: float, height: float):
    """A figure with no layout engine: the grids below place every axes by fixed margins in
    inches (the engines' extra text-measuring pass cost a third of the drawing time)."""
    return plt.figure(figsize=(width, height))


@dataclass(frozen=True)
class Margins:
    """A figure's margins and the gaps between its axes, in inches."""

    top: float
    bottom: float
    left: float = 0.85
    right: float = 0.2
    hgap: float = 0.55
    wgap: float = 0.75

    def fractions(self, size, rows: int, cols: int) -> dict:
        """The GridSpec parameters for a figure of ``size`` (w, h) inches with rows x cols axes."""
        w, h = size
        ax_h = (h - self.top - self.bottom - self.hgap * (rows - 1)) / rows
        ax_w = (w - self.left - self.right - self.wgap * (cols - 1)) / cols
        return dict(left=self.left / w, right=1 - self.right / w, top=1 - self.top / h, bottom=self.bottom / h,
                    hspace=self.hgap / ax_h, wspace=self.wgap / ax_w)


def grid(fig, rows: int, cols: int, margins: Margins, *, width_ratios=None, height_ratios=None):
    """A GridSpec with its ``margins`` and the gaps between axes given in inches."""
    return fig.add_gridspec(rows, cols, **margins.fractions(fig.get_size_inches(), rows, cols),
                            width_ratios=width_ratios, height_ratios=height_ratios)


def place(fig, gs, width: float, height: float, margins: Margins) -> None:
    """Resize a figure built ahead (``figure_frames``) and move its grid's axes to where
    ``figure(width, height)`` and ``grid(...)`` with these ``margins`` would have put them."""
    fig.set_size_inches(width, height)
    rows, cols = gs.get_geometry()
    gs.update(**margins.fractions((width, height), rows, cols))


def save(fig, path: Path, dpi: int = DPI) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=dpi, pil_kwargs={"compress_level": PNG_COMPRESS})
    plt.close(fig)
    return path


def panel_title(ax, text: str, size: float = 8) -> None:
    """A left-aligned title at a fixed height (``y`` given: no per-draw title placement)."""
    ax.set_title(text, fontsize=size, loc="left", y=1.0, pad=4)


def title(fig, text: str, size: float | None = None) -> None:
    sized = {} if size is None else {"fontsize": size}       # else the figure title's own size
    fig.suptitle(text, y=1 - 0.08 / fig.get_size_inches()[1], va="top", **sized)


def legend_rows(n_handles: int, ncol: int) -> int:
    return -(-n_handles // max(1, ncol))


#: points per character and per entry besides its text (handle and spacing), at 8 pt
LEGEND_CHAR_PT, LEGEND_ENTRY_PT = 4.6, 40.0


def legend_columns(labels: list[str], width: float, most: int = 6) -> int:
    """The most columns (at most ``most``) in which the ``labels`` fit across ``width``
    inches when matplotlib sizes every column to its widest entry."""
    for ncol in range(min(most, len(labels)), 1, -1):
        rows = legend_rows(len(labels), ncol)
        widest = [max(len(labels[r * ncol + c]) for r in range(rows) if r * ncol + c < len(labels))
                  for c in range(ncol)]
        if sum(w * LEGEND_CHAR_PT + LEGEND_ENTRY_PT for w in widest) <= width * 72 * 0.96:
            return ncol
    return 1


LEGEND_ROW = 0.2   # inches per legend row
LEGEND_COLUMNS = 6


def legend_height(groups: list[list], ncol: int = LEGEND_COLUMNS, width: float = 10.0) -> float:
    """Inches the legends of ``legend_below`` take in a figure ``width`` inches wide."""
    rows = 0
    for g in groups:
        if g:
            rows += legend_rows(len(g), legend_columns([h.get_label() for h in g], width, ncol))
    return LEGEND_ROW * rows + 0.05


def legend_below(fig, groups: list[list], ncol: int = LEGEND_COLUMNS) -> None:
    """Legends under the panels, outside every axes so they cover no data: one block per
    group of handles (the followers, then the markers), each filled row by row with at
    most ``ncol`` columns."""
    y = 0.03 / fig.get_size_inches()[1]
    most = ncol
    for handles in reversed([g for g in groups if g]):
        ncol = legend_columns([h.get_label() for h in handles], fig.get_size_inches()[0], most)
        rows = legend_rows(len(handles), ncol)
        # matplotlib fills columns first: reorder so the handles read row by row
        order = [handles[r * ncol + c] for c in range(ncol) for r in range(rows) if r * ncol + c < len(handles)]
        fig.legend(handles=order, loc="lower center", bbox_to_anchor=(0.5, y), ncol=ncol, fontsize=8,
                   frameon=False, handlelength=3.0, columnspacing=1.8, borderpad=0.1, borderaxespad=0.0)
        y += rows * LEGEND_ROW / fig.get_size_inches()[1]
