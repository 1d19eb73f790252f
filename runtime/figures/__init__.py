"""The figures room: Figures 2-7 of the paper, and any law's series, as PNG files.

``draw`` is the entry point (``write_figures``, ``prewarm``, ``start_figures``); ``pool``,
``worker``, ``warm``, ``frames`` and ``cache`` draw in worker processes started early; one
module per figure (``paths``, ``series``, ``triggers``) on ``style`` and ``layout``. It
imports ``results`` and the rooms below it, never ``recording``. matplotlib is imported only
where a figure is drawn. docs/architecture.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .comparison import law_timing as law_timing
    from .draw import FIG_SERIES as FIG_SERIES
    from .draw import PAPER_SERIES as PAPER_SERIES
    from .draw import fig_comparison as fig_comparison
    from .draw import figure_jobs as figure_jobs
    from .draw import job_cost as job_cost
    from .draw import prewarm as prewarm
    from .draw import series_of as series_of
    from .draw import spare_core as spare_core
    from .draw import start_figures as start_figures
    from .draw import write_figures as write_figures
    from .layout import MAX_INTERVAL_BARS as MAX_INTERVAL_BARS
    from .layout import RASTER_TICKS as RASTER_TICKS
    from .layout import Timing as Timing
    from .layout import axis_choice as axis_choice
    from .layout import broadcast_rate as broadcast_rate
    from .layout import envelope as envelope
    from .layout import follower_ranges as follower_ranges
    from .layout import interval_bins as interval_bins
    from .layout import is_dense as is_dense
    from .layout import nice_ceil as nice_ceil
    from .layout import raster_windows as raster_windows
    from .layout import rate_bin_ticks as rate_bin_ticks
    from .layout import thinned_indices as thinned_indices
    from .layout import transient_end as transient_end
    from .paths import group_indices as group_indices
    from .pool import run_here as run_here
    from .style import legend_columns as legend_columns
    from .triggers import fig_triggers as fig_triggers
    from .warm import steps as steps
    from .worker import parse_plan as parse_plan

_MODULE_OF = {
    "FIG_SERIES": "draw",
    "MAX_INTERVAL_BARS": "layout",
    "PAPER_SERIES": "draw",
    "RASTER_TICKS": "layout",
    "Timing": "layout",
    "axis_choice": "layout",
    "broadcast_rate": "layout",
    "envelope": "layout",
    "fig_comparison": "draw",
    "fig_triggers": "triggers",
    "figure_jobs": "draw",
    "follower_ranges": "layout",
    "group_indices": "paths",
    "interval_bins": "layout",
    "is_dense": "layout",
    "job_cost": "draw",
    "law_timing": "comparison",
    "legend_columns": "style",
    "nice_ceil": "layout",
    "parse_plan": "worker",
    "prewarm": "draw",
    "raster_windows": "layout",
    "rate_bin_ticks": "layout",
    "run_here": "pool",
    "series_of": "draw",
    "spare_core": "draw",
    "start_figures": "draw",
    "steps": "warm",
    "thinned_indices": "layout",
    "transient_end": "layout",
    "write_figures": "draw",
}
__all__ = [
    "FIG_SERIES", "MAX_INTERVAL_BARS", "PAPER_SERIES", "RASTER_TICKS", "Timing", "axis_choice", "broadcast_rate",
    "envelope", "fig_comparison", "fig_triggers", "figure_jobs", "follower_ranges", "group_indices", "interval_bins",
    "is_dense", "job_cost", "law_timing", "legend_columns", "nice_ceil", "parse_plan", "prewarm", "raster_windows",
    "rate_bin_ticks", "run_here", "series_of", "spare_core", "start_figures", "steps", "thinned_indices",
    "transient_end", "write_figures",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
