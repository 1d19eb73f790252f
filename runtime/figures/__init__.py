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
    from .draw import PAPER_SERIES as PAPER_SERIES
    from .draw import fig_comparison as fig_comparison
    from .draw import figure_jobs as figure_jobs
    from .draw import job_cost as job_cost
    from .draw import prewarm as prewarm
    from .draw import series_of as series_of
    from .draw import spare_core as spare_core
    from .draw import start_figures as start_figures
    from .draw import write_figures as write_figures
    from .layout import RASTER_TICKS as RASTER_TICKS
    from .layout import axis_choice as axis_choice
    from .layout import broadcast_rate as broadcast_rate
    from .layout import envelope as envelope
    from .layout import nice_ceil as nice_ceil
    from .layout import raster_windows as raster_windows
    from .layout import thinned_indices as thinned_indices
    from .layout import transient_end as transient_end
    from .pool import run_here as run_here
    from .warm import steps as steps
    from .worker import parse_plan as parse_plan

_MODULE_OF = {
    "PAPER_SERIES": "draw",
    "RASTER_TICKS": "layout",
    "axis_choice": "layout",
    "broadcast_rate": "layout",
    "envelope": "layout",
    "fig_comparison": "draw",
    "figure_jobs": "draw",
    "job_cost": "draw",
    "nice_ceil": "layout",
    "parse_plan": "worker",
    "prewarm": "draw",
    "raster_windows": "layout",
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
    "PAPER_SERIES", "RASTER_TICKS", "axis_choice", "broadcast_rate", "envelope", "fig_comparison", "figure_jobs",
    "job_cost", "nice_ceil", "parse_plan", "prewarm", "raster_windows", "run_here", "series_of", "spare_core",
    "start_figures", "steps", "thinned_indices", "transient_end", "write_figures",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
