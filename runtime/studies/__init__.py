"""The studies room: the work behind ``zenform sim``, ``sweep``, ``compare`` and ``report``.

``jobs`` (a reference run into a run directory), ``sweep`` (grids of runs: ``point`` one
point, ``executors`` local processes, ``cluster`` Dask, ``store`` the Parquet table,
``tables`` the CSV, markdown and plot, ``progress`` the progress line), ``report`` (the
self-contained HTML page) and ``paper_table`` (the paper's Table 4). The top room: it may
import every other room. docs/studies.md, docs/sweeps.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .cluster import ClusterError as ClusterError
    from .executors import local_rows as local_rows
    from .jobs import simulate_in_memory as simulate_in_memory
    from .jobs import simulate_to_dir as simulate_to_dir
    from .paper_table import PAPER_TABLE4 as PAPER_TABLE4
    from .paper_table import ROW_NAMES as ROW_NAMES
    from .paper_table import UNIT_NOTE as UNIT_NOTE
    from .paper_table import follower_counts as follower_counts
    from .paper_table import paper_value as paper_value
    from .paper_table import per_follower_text as per_follower_text
    from .paper_table import row_names as row_names
    from .paper_table import row_value as row_value
    from .paper_table import table4_rows as table4_rows
    from .point import PointTask as PointTask
    from .point import process_code as process_code
    from .point import run_task as run_task
    from .progress import SweepProgress as SweepProgress
    from .progress import clock_text as clock_text
    from .report import build_report as build_report
    from .report import is_matrix as is_matrix
    from .report import write_report as write_report
    from .sweep import FAILED as FAILED
    from .sweep import METRIC_COLUMNS as METRIC_COLUMNS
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
    "ClusterError": "cluster",
    "FAILED": "sweep",
    "Grid": "sweep",
    "METRIC_COLUMNS": "sweep",
    "NOT_CONVERGED": "sweep",
    "PAPER_TABLE4": "paper_table",
    "PointTask": "point",
    "ROW_NAMES": "paper_table",
    "RUNS": "sweep",
    "SweepProgress": "progress",
    "UNIT_NOTE": "paper_table",
    "build_report": "report",
    "clock_text": "progress",
    "follower_counts": "paper_table",
    "is_matrix": "report",
    "late_error": "sweep",
    "local_rows": "executors",
    "paper_value": "paper_table",
    "parse_vary": "sweep",
    "per_follower_text": "paper_table",
    "plot_sweep": "sweep",
    "point_dir_name": "sweep",
    "prepare_folder": "sweep",
    "process_code": "point",
    "row_names": "paper_table",
    "row_value": "paper_table",
    "run_point": "sweep",
    "run_sweep": "sweep",
    "run_task": "point",
    "simulate_in_memory": "jobs",
    "simulate_to_dir": "jobs",
    "summarise": "sweep",
    "table4_rows": "paper_table",
    "write_report": "report",
    "write_table": "sweep",
}
__all__ = [
    "FAILED", "METRIC_COLUMNS", "NOT_CONVERGED", "PAPER_TABLE4", "ROW_NAMES", "RUNS", "UNIT_NOTE", "ClusterError",
    "Grid", "PointTask", "SweepProgress", "build_report", "clock_text", "follower_counts", "is_matrix", "late_error",
    "local_rows", "paper_value", "parse_vary", "per_follower_text", "plot_sweep", "point_dir_name", "prepare_folder",
    "process_code", "row_names", "row_value", "run_point", "run_sweep", "run_task", "simulate_in_memory",
    "simulate_to_dir", "summarise", "table4_rows", "write_report", "write_table",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
