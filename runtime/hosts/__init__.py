"""The hosts room: multi-host runs, with one ``zenform host`` daemon per machine.

``daemon`` (the daemon), ``launch`` (``zenform run --hosts``: the followers on the daemons,
the coordinator here), ``plane`` (the host plane's keys, messages and secrets),
``placement`` (which host runs which followers) and ``identity`` (version and code hash).
It imports ``launch`` and the rooms below it. docs/multi-host.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .daemon import serve_host as serve_host
    from .identity import Identity as Identity
    from .launch import HostPlane as HostPlane
    from .launch import run_hosted as run_hosted
    from .placement import place as place
    from .plane import Assign as Assign
    from .plane import HostCodec as HostCodec
    from .plane import HostRefused as HostRefused
    from .plane import HostRejected as HostRejected
    from .plane import HostsMissing as HostsMissing
    from .plane import Probe as Probe
    from .plane import Refused as Refused
    from .plane import check_host_name as check_host_name
    from .plane import host_key as host_key
    from .plane import run_secret as run_secret

_MODULE_OF = {
    "Assign": "plane",
    "HostCodec": "plane",
    "HostPlane": "launch",
    "HostRefused": "plane",
    "HostRejected": "plane",
    "HostsMissing": "plane",
    "Identity": "identity",
    "Probe": "plane",
    "Refused": "plane",
    "check_host_name": "plane",
    "host_key": "plane",
    "place": "placement",
    "run_hosted": "launch",
    "run_secret": "plane",
    "serve_host": "daemon",
}
__all__ = [
    "Assign", "HostCodec", "HostPlane", "HostRefused", "HostRejected", "HostsMissing", "Identity", "Probe", "Refused",
    "check_host_name", "host_key", "place", "run_hosted", "run_secret", "serve_host",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
