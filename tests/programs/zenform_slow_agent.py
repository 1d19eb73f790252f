"""A test-only plug-in law: ``zenform_dummy_agent.DummyAgent`` whose follower ``SLOW``
sleeps ``SLOW_S`` seconds in its step of tick ``SLOW_TICK`` (pacing tests: that tick ends
late, and that agent is named as the last to finish it). The maths is DummyAgent's."""

from __future__ import annotations

import time

from zenform_dummy_agent import DummyAgent

SLOW, SLOW_TICK, SLOW_S = 2, 10, 0.15


class SlowAgent(DummyAgent):
    def step(self, k: int, held) -> bool:
        if self.index == SLOW and k == SLOW_TICK:
            time.sleep(SLOW_S)
        return super().step(k, held)
