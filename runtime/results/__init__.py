"""The results room: what a run produced and where it is kept.

``result`` (``SimResult``, the same for every engine and law), ``rundir`` (the run
directory), ``metrics``, ``traffic`` and ``traffic_model`` (``traffic.json``), ``diff`` and
``show`` (comparing and showing run directories). It imports ``network``, ``transport``,
``wire``, ``errors`` and ``zenform.agents``, never the figures or the recordings, which are
drawn by whoever owns the run. docs/architecture.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .diff import compare_array as compare_array
    from .diff import diff_runs as diff_runs
    from .diff import differing as differing
    from .diff import first_trigger_difference as first_trigger_difference
    from .metrics import DEFAULT_TOL as DEFAULT_TOL
    from .metrics import compute_metrics as compute_metrics
    from .metrics import convergence_index as convergence_index
    from .result import SERIES as SERIES
    from .result import SimResult as SimResult
    from .rundir import RunDir as RunDir
    from .rundir import RunDirError as RunDirError
    from .rundir import atomic_write_bytes as atomic_write_bytes
    from .rundir import current_umask as current_umask
    from .rundir import default_run_dir as default_run_dir
    from .rundir import load_fault_events as load_fault_events
    from .rundir import load_manifest_and_result as load_manifest_and_result
    from .show import Table as Table
    from .show import describe_pacing as describe_pacing
    from .show import fault_tables as fault_tables
    from .show import fmt_value as fmt_value
    from .show import oriented as oriented
    from .show import overview as overview
    from .show import read_json as read_json
    from .show import summary_table as summary_table
    from .show import traffic_tables as traffic_tables
    from .traffic import AgentCounters as AgentCounters
    from .traffic import CoordinatorCounters as CoordinatorCounters
    from .traffic import build_traffic as build_traffic
    from .traffic_model import clock_plane as clock_plane
    from .traffic_model import default_sync as default_sync
    from .traffic_model import kernel_summary as kernel_summary
    from .traffic_model import periodic_baseline as periodic_baseline
    from .traffic_model import plane_summary as plane_summary

_MODULE_OF = {
    "AgentCounters": "traffic",
    "CoordinatorCounters": "traffic",
    "DEFAULT_TOL": "metrics",
    "RunDir": "rundir",
    "RunDirError": "rundir",
    "SERIES": "result",
    "SimResult": "result",
    "Table": "show",
    "atomic_write_bytes": "rundir",
    "build_traffic": "traffic",
    "clock_plane": "traffic_model",
    "compare_array": "diff",
    "compute_metrics": "metrics",
    "convergence_index": "metrics",
    "current_umask": "rundir",
    "default_run_dir": "rundir",
    "default_sync": "traffic_model",
    "describe_pacing": "show",
    "diff_runs": "diff",
    "differing": "diff",
    "fault_tables": "show",
    "first_trigger_difference": "diff",
    "fmt_value": "show",
    "kernel_summary": "traffic_model",
    "load_fault_events": "rundir",
    "load_manifest_and_result": "rundir",
    "oriented": "show",
    "overview": "show",
    "periodic_baseline": "traffic_model",
    "plane_summary": "traffic_model",
    "read_json": "show",
    "summary_table": "show",
    "traffic_tables": "show",
}
__all__ = [
    "DEFAULT_TOL", "SERIES", "AgentCounters", "CoordinatorCounters", "RunDir", "RunDirError", "SimResult", "Table",
    "atomic_write_bytes", "build_traffic", "clock_plane", "compare_array", "compute_metrics", "convergence_index",
    "current_umask", "default_run_dir", "default_sync", "describe_pacing", "diff_runs", "differing", "fault_tables",
    "first_trigger_difference", "fmt_value", "kernel_summary", "load_fault_events", "load_manifest_and_result",
    "oriented", "overview", "periodic_baseline", "plane_summary", "read_json", "summary_table", "traffic_tables",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
