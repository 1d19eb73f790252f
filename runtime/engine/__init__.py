"""The engine room: the in-process reference engine and what every engine builds first.

``reference`` runs every follower in one process (``zenform sim``); ``factory`` turns a
run's agent factory into a callable and says what each listener holds before tick 0. It
imports ``figures``, ``recording``, ``results`` and the rooms below them, and
``zenform.agents``. docs/architecture.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .factory import agent_factory_for as agent_factory_for
    from .factory import broadcast_length as broadcast_length
    from .factory import held_rows as held_rows
    from .factory import initial_broadcasts as initial_broadcasts
    from .factory import law_info as law_info
    from .factory import neighbours_of as neighbours_of
    from .factory import warm_kernel_cache as warm_kernel_cache
    from .factory import warm_up as warm_up
    from .reference import run_reference as run_reference

_MODULE_OF = {
    "agent_factory_for": "factory",
    "broadcast_length": "factory",
    "held_rows": "factory",
    "initial_broadcasts": "factory",
    "law_info": "factory",
    "neighbours_of": "factory",
    "run_reference": "reference",
    "warm_kernel_cache": "factory",
    "warm_up": "factory",
}
__all__ = [
    "agent_factory_for", "broadcast_length", "held_rows", "initial_broadcasts", "law_info", "neighbours_of",
    "run_reference", "warm_kernel_cache", "warm_up",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
