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
    from .code_hash import CodeHashes as CodeHashes
    from .code_hash import code_hashes as code_hashes
    from .code_hash import code_hashes_for as code_hashes_for
    from .code_hash import law_hash as law_hash
    from .code_hash import mismatch as mismatch
    from .code_hash import short as short
    from .code_hash import token as token
    from .code_hash import token_mismatch as token_mismatch
    from .code_hash import zenform_hash as zenform_hash
    from .diff import compare_array as compare_array
    from .diff import compare_triggers as compare_triggers
    from .diff import diff_runs as diff_runs
    from .diff import differing as differing
    from .diff import first_trigger_difference as first_trigger_difference
    from .failure import as_law_error as as_law_error
    from .failure import fault_reason as fault_reason
    from .failure import law_error as law_error
    from .metrics import DEFAULT_TOL as DEFAULT_TOL
    from .metrics import Presentation as Presentation
    from .metrics import compute_metrics as compute_metrics
    from .metrics import convergence_index as convergence_index
    from .metrics import presentation as presentation
    from .result import SERIES as SERIES
    from .result import SimResult as SimResult
    from .rundir import PartialRecord as PartialRecord
    from .rundir import RunDir as RunDir
    from .rundir import RunDirError as RunDirError
    from .rundir import atomic_write_bytes as atomic_write_bytes
    from .rundir import current_umask as current_umask
    from .rundir import default_run_dir as default_run_dir
    from .rundir import load_fault_events as load_fault_events
    from .rundir import load_manifest_and_result as load_manifest_and_result
    from .rundir import partial_summary as partial_summary
    from .show import Table as Table
    from .show import describe_pacing as describe_pacing
    from .show import fault_tables as fault_tables
    from .show import fmt_value as fmt_value
    from .show import oriented as oriented
    from .show import overview as overview
    from .show import read_json as read_json
    from .show import summary_table as summary_table
    from .show import traffic_tables as traffic_tables
    from .show import worst_text as worst_text
    from .traffic import AgentCounters as AgentCounters
    from .traffic import CoordinatorCounters as CoordinatorCounters
    from .traffic import build_traffic as build_traffic
    from .traffic import read_traffic as read_traffic
    from .traffic_model import clock_plane as clock_plane
    from .traffic_model import default_sync as default_sync
    from .traffic_model import kernel_summary as kernel_summary
    from .traffic_model import periodic_baseline as periodic_baseline
    from .traffic_model import plane_summary as plane_summary

_MODULE_OF = {
    "AgentCounters": "traffic",
    "CodeHashes": "code_hash",
    "CoordinatorCounters": "traffic",
    "DEFAULT_TOL": "metrics",
    "PartialRecord": "rundir",
    "Presentation": "metrics",
    "RunDir": "rundir",
    "RunDirError": "rundir",
    "SERIES": "result",
    "SimResult": "result",
    "Table": "show",
    "as_law_error": "failure",
    "atomic_write_bytes": "rundir",
    "build_traffic": "traffic",
    "clock_plane": "traffic_model",
    "code_hashes": "code_hash",
    "code_hashes_for": "code_hash",
    "compare_array": "diff",
    "compare_triggers": "diff",
    "compute_metrics": "metrics",
    "convergence_index": "metrics",
    "current_umask": "rundir",
    "default_run_dir": "rundir",
    "default_sync": "traffic_model",
    "describe_pacing": "show",
    "diff_runs": "diff",
    "differing": "diff",
    "fault_reason": "failure",
    "fault_tables": "show",
    "first_trigger_difference": "diff",
    "fmt_value": "show",
    "kernel_summary": "traffic_model",
    "law_error": "failure",
    "law_hash": "code_hash",
    "load_fault_events": "rundir",
    "load_manifest_and_result": "rundir",
    "mismatch": "code_hash",
    "oriented": "show",
    "overview": "show",
    "partial_summary": "rundir",
    "periodic_baseline": "traffic_model",
    "plane_summary": "traffic_model",
    "presentation": "metrics",
    "read_json": "show",
    "read_traffic": "traffic",
    "short": "code_hash",
    "summary_table": "show",
    "token": "code_hash",
    "token_mismatch": "code_hash",
    "traffic_tables": "show",
    "worst_text": "show",
    "zenform_hash": "code_hash",
}
__all__ = [
    "DEFAULT_TOL", "SERIES", "AgentCounters", "CodeHashes", "CoordinatorCounters", "PartialRecord", "Presentation",
    "RunDir", "RunDirError", "SimResult", "Table", "as_law_error", "atomic_write_bytes", "build_traffic",
    "clock_plane", "code_hashes", "code_hashes_for", "compare_array", "compare_triggers", "compute_metrics",
    "convergence_index", "current_umask", "default_run_dir", "default_sync", "describe_pacing", "diff_runs",
    "differing", "fault_reason", "fault_tables", "first_trigger_difference", "fmt_value", "kernel_summary",
    "law_error", "law_hash", "load_fault_events", "load_manifest_and_result", "mismatch", "oriented", "overview",
    "partial_summary", "periodic_baseline", "plane_summary", "presentation", "read_json", "read_traffic", "short",
    "summary_table", "token", "token_mismatch", "traffic_tables", "worst_text", "zenform_hash",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
