"""The studies room: the work behind ``zenform sim``, ``sweep``, ``compare`` and ``report``.

``jobs`` (a reference run into a run directory), ``sweep`` (grids of runs in parallel
processes), ``report`` (the self-contained HTML page) and ``paper_table`` (the paper's
Table 4). The top room: it may import every other room. docs/studies.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .jobs import simulate_in_memory as simulate_in_memory
    from .jobs import simulate_to_dir as simulate_to_dir
    from .paper_table import PAPER_TABLE4 as PAPER_TABLE4
    from .paper_table import ROW_NAMES as ROW_NAMES
    from .paper_table import UNIT_NOTE as UNIT_NOTE
    from .paper_table import follower_counts as follower_counts
    from .paper_table import paper_value as paper_value
    from .paper_table import per_follower_text as per_follower_text
    from .paper_table import row_value as row_value
    from .paper_table import table4_rows as table4_rows
    from .report import write_report as write_report
    from .sweep import FAILED as FAILED
    from .sweep import NOT_CONVERGED as NOT_CONVERGED
    from .sweep import RUNS as RUNS
    from .sweep import Grid as Grid
    from .sweep import late_error as late_error
    from .sweep import parse_vary as parse_vary
    from .sweep import plot_sweep as plot_sweep
    from .sweep import point_dir_name as point_dir_name
    from .sweep import prepare_folder as prepare_folder
    from .sweep import run_point as run_point
    from .sweep import run_sweep as run_sweep
    from .sweep import summarise as summarise
    from .sweep import write_table as write_table

_MODULE_OF = {
    "FAILED": "sweep",
    "Grid": "sweep",
    "NOT_CONVERGED": "sweep",
    "PAPER_TABLE4": "paper_table",
    "ROW_NAMES": "paper_table",
    "RUNS": "sweep",
    "UNIT_NOTE": "paper_table",
    "follower_counts": "paper_table",
    "late_error": "sweep",
    "paper_value": "paper_table",
    "parse_vary": "sweep",
    "per_follower_text": "paper_table",
    "plot_sweep": "sweep",
    "point_dir_name": "sweep",
    "prepare_folder": "sweep",
    "row_value": "paper_table",
    "run_point": "sweep",
    "run_sweep": "sweep",
    "simulate_in_memory": "jobs",
    "simulate_to_dir": "jobs",
    "summarise": "sweep",
    "table4_rows": "paper_table",
    "write_report": "report",
    "write_table": "sweep",
}
__all__ = [
    "FAILED", "NOT_CONVERGED", "PAPER_TABLE4", "ROW_NAMES", "RUNS", "UNIT_NOTE", "Grid", "follower_counts",
    "late_error", "paper_value", "parse_vary", "per_follower_text", "plot_sweep", "point_dir_name", "prepare_folder",
    "row_value", "run_point", "run_sweep", "simulate_in_memory", "simulate_to_dir", "summarise", "table4_rows",
    "write_report", "write_table",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
