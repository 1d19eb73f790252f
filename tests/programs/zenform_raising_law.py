"""A plug-in law that raises: the consensus law, whose follower 3 raises ``ValueError`` in
tick 50 (tests/runtime/launch/test_law_failure.py). Its ``check`` is a frame of the law's own
below ``step``, so the tests can see both of the law's lines on stderr."""

from __future__ import annotations

from zenform.agents.laws.consensus import EventConsensus

FAILING, AT_TICK = 3, 50


def check(index: int, k: int) -> None:
    if index == FAILING and k == AT_TICK:
        raise ValueError(f"follower {index} refuses tick {k}")


class RaisingConsensus(EventConsensus):
    def __init__(self, scenario, index: int):
        super().__init__(scenario, index)
        self.index = index

    def step(self, k: int, held):
        check(self.index, k)
        return super().step(k, held)


class RaisingAtStart(EventConsensus):
    """Follower 3's constructor raises (its neighbours build it too, for its initial broadcast)."""

    def __init__(self, scenario, index: int):
        super().__init__(scenario, index)
        check(index, AT_TICK)
