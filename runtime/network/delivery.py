"""The delivery rule of every engine: a broadcast made at the end of tick k is held from tick k+1.

Tick k integrates over ``[k h, (k+1) h]``; a follower that triggers in tick k broadcasts at
``t_s = (k + 1) h``, so its neighbours hold that broadcast from tick ``k + 1`` on (plus any
delay the fault schedule adds, in whole ticks). At t = 0 the initial broadcasts count as held
(sent, by convention, at the end of tick -1). The in-process engines, the distributed agent
and the fault replay all use ``held_from``.
"""

from __future__ import annotations

#: the "sent tick" of the initial broadcasts: held from tick 0
INITIAL_SENT_TICK = -1


def held_from(sent_tick: int, delay: int = 0) -> int:
    """The first tick at which a broadcast made at the end of tick ``sent_tick`` is held
    (``delay`` ticks late: a fault)."""
    return sent_tick + 1 + delay
