"""The transport room: the ``Transport`` protocol and its implementations.

``bus`` is the seam (one participant's session, its two planes, the shared inbox, the
watchdog); ``zenoh_transport`` and ``zenoh_config`` are Zenoh (the only modules that
import ``zenoh``), ``memory`` the in-process transport for tests, ``security`` the mTLS
router configuration. It imports only ``wire`` and ``errors``. docs/architecture.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .bus import CLOCK as CLOCK
    from .bus import CONTROL as CONTROL
    from .bus import PLANES as PLANES
    from .bus import Inbox as Inbox
    from .bus import InboxOverflow as InboxOverflow
    from .bus import Planes as Planes
    from .bus import Presence as Presence
    from .bus import Publisher as Publisher
    from .bus import Subscriber as Subscriber
    from .bus import Ticker as Ticker
    from .bus import Token as Token
    from .bus import Transport as Transport
    from .bus import Watchdog as Watchdog
    from .bus import as_planes as as_planes
    from .bus import find_stop as find_stop
    from .bus import read_batch as read_batch
    from .memory import Hub as Hub
    from .memory import matches as matches
    from .shared import shared_planes as shared_planes
    from .zenoh_transport import ZenohTransport as ZenohTransport
    from .zenoh_transport import free_port as free_port
    from .zenoh_transport import loopback_endpoint as loopback_endpoint
    from .zenoh_transport import open_client as open_client
    from .zenoh_transport import open_planes as open_planes

_MODULE_OF = {
    "CLOCK": "bus",
    "CONTROL": "bus",
    "Hub": "memory",
    "Inbox": "bus",
    "InboxOverflow": "bus",
    "PLANES": "bus",
    "Planes": "bus",
    "Presence": "bus",
    "Publisher": "bus",
    "Subscriber": "bus",
    "Ticker": "bus",
    "Token": "bus",
    "Transport": "bus",
    "Watchdog": "bus",
    "ZenohTransport": "zenoh_transport",
    "as_planes": "bus",
    "find_stop": "bus",
    "free_port": "zenoh_transport",
    "loopback_endpoint": "zenoh_transport",
    "matches": "memory",
    "open_client": "zenoh_transport",
    "open_planes": "zenoh_transport",
    "read_batch": "bus",
    "shared_planes": "shared",
}
__all__ = [
    "CLOCK", "CONTROL", "PLANES", "Hub", "Inbox", "InboxOverflow", "Planes", "Presence", "Publisher", "Subscriber",
    "Ticker", "Token", "Transport", "Watchdog", "ZenohTransport", "as_planes", "find_stop", "free_port",
    "loopback_endpoint", "matches", "open_client", "open_planes", "read_batch", "shared_planes",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
