"""The lockstep room: the lock-step core of a distributed run.

One follower's ``node`` (with ``seat``, ``inbound``, ``presence``, ``finish``, ``stop_watch``), the
``coordinator`` (with ``clocks`` and ``admission``), real-time ``pacing``, ``cpu`` and the
frozen ``options`` every participant is built with. Each part runs on any
``transport.bus.Transport``. It imports ``engine`` and the rooms below it; agent processes
import it at start-up, so its modules import no matplotlib and no rerun. docs/runtime.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .admission import DRAIN_BATCH as DRAIN_BATCH
    from .admission import HELLO_BATCH as HELLO_BATCH
    from .admission import Membership as Membership
    from .admission import read_batch as read_batch
    from .clocks import ClockWire as ClockWire
    from .clocks import Duties as Duties
    from .clocks import GrantClock as GrantClock
    from .clocks import NeighbourClock as NeighbourClock
    from .clocks import Schedule as Schedule
    from .coordinator import Coordinator as Coordinator
    from .coordinator import CoordinatorReport as CoordinatorReport
    from .feeds import Feeds as Feeds
    from .finish import REPORTED as REPORTED
    from .finish import EndOfRun as EndOfRun
    from .finish import final_counts as final_counts
    from .finish import result_of as result_of
    from .inbound import Inbound as Inbound
    from .node import DECLARED as DECLARED
    from .node import GATHERED as GATHERED
    from .node import READY as READY
    from .node import AgentNode as AgentNode
    from .options import ClockOptions as ClockOptions
    from .options import CoordinatorHooks as CoordinatorHooks
    from .options import NodeOptions as NodeOptions
    from .options import Pacing as Pacing
    from .options import Progress as Progress
    from .options import Timeouts as Timeouts
    from .pacing import LateTicks as LateTicks
    from .pacing import Pace as Pace
    from .pacing import describe as describe
    from .pacing import summarise as summarise
    from .presence import Roster as Roster
    from .seat import Seat as Seat
    from .stop_watch import StopWatch as StopWatch

_MODULE_OF = {
    "AgentNode": "node",
    "ClockOptions": "options",
    "ClockWire": "clocks",
    "Coordinator": "coordinator",
    "CoordinatorHooks": "options",
    "CoordinatorReport": "coordinator",
    "DECLARED": "node",
    "DRAIN_BATCH": "admission",
    "Duties": "clocks",
    "EndOfRun": "finish",
    "Feeds": "feeds",
    "GATHERED": "node",
    "GrantClock": "clocks",
    "HELLO_BATCH": "admission",
    "Inbound": "inbound",
    "LateTicks": "pacing",
    "Membership": "admission",
    "NeighbourClock": "clocks",
    "NodeOptions": "options",
    "Pace": "pacing",
    "Pacing": "options",
    "Progress": "options",
    "READY": "node",
    "REPORTED": "finish",
    "Roster": "presence",
    "Schedule": "clocks",
    "Seat": "seat",
    "StopWatch": "stop_watch",
    "Timeouts": "options",
    "describe": "pacing",
    "final_counts": "finish",
    "read_batch": "admission",
    "result_of": "finish",
    "summarise": "pacing",
}
__all__ = [
    "DECLARED", "DRAIN_BATCH", "GATHERED", "HELLO_BATCH", "READY", "REPORTED", "AgentNode", "ClockOptions",
    "ClockWire", "Coordinator", "CoordinatorHooks", "CoordinatorReport", "Duties", "EndOfRun", "Feeds", "GrantClock",
    "Inbound", "LateTicks", "Membership", "NeighbourClock", "NodeOptions", "Pace", "Pacing", "Progress", "Roster",
    "Schedule", "Seat", "StopWatch", "Timeouts", "describe", "final_counts", "read_batch", "result_of", "summarise",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
