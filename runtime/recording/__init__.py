"""The recording room: rerun recordings of a run, replayed from a run directory or live.

``replay`` (a finished run in bulk), ``live`` (each agent's part and the launcher's),
``stream`` (ids, streams, the blueprint, merging parts), ``draw`` (what a history is drawn
as), ``analytics`` (rerun's usage analytics off before rerun is imported) and ``options``.
It imports ``results`` and the rooms below it, never ``figures``. rerun is imported only
when a recording is made. docs/runtime.md, "What a recording holds".
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .analytics import analytics_off as analytics_off
    from .live import AgentRecorder as AgentRecorder
    from .live import log_shared as log_shared
    from .options import RecordingOptions as RecordingOptions
    from .options import rerun_face as rerun_face
    from .replay import log_run as log_run
    from .replay import replay_run as replay_run
    from .stream import DEFAULT_STRIDE as DEFAULT_STRIDE
    from .stream import DEFAULT_TRAIL as DEFAULT_TRAIL
    from .stream import merge_rrd as merge_rrd
    from .stream import open_stream as open_stream

_MODULE_OF = {
    "AgentRecorder": "live",
    "DEFAULT_STRIDE": "stream",
    "DEFAULT_TRAIL": "stream",
    "RecordingOptions": "options",
    "analytics_off": "analytics",
    "log_run": "replay",
    "log_shared": "live",
    "merge_rrd": "stream",
    "open_stream": "stream",
    "replay_run": "replay",
    "rerun_face": "options",
}
__all__ = [
    "DEFAULT_STRIDE", "DEFAULT_TRAIL", "AgentRecorder", "RecordingOptions", "analytics_off", "log_run", "log_shared",
    "merge_rrd", "open_stream", "replay_run", "rerun_face",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
