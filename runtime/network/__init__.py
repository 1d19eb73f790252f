"""The network room: what happens to a broadcast between sender and receiver, for every engine.

``delivery`` is the rule that a broadcast made at the end of tick k is held from tick k+1;
``faults`` is fault injection (the ``[faults]`` schedule, its seeded per-link decisions and
the fault record). It imports only ``wire``, ``errors`` and ``zenform.agents``, never the
transport. docs/architecture.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).

from .delivery import held_from as held_from
from .faults import crash_ticks as crash_ticks
