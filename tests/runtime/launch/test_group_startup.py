"""Start-up of the nodes one thread drives (scale mode): a node failing before it is ready
ends its mates at once, dismissed; a node waiting for its first grant repeats the Hellos
of its ready mates (``AgentNode._hellos``)."""

from __future__ import annotations

import pytest

from zenform.runtime.launch.spawn import run_nodes
from zenform.runtime.lockstep.node import DECLARED, READY, AgentNode


class FakeNode:
    """A node's ``phases``: ``script`` are its phases; an exception in it is raised there."""

    def __init__(self, i: int, script: list):
        self.i, self.script = i, script
        self.dismissed = False
        self.advanced = 0
        self.closed = False

    def phases(self):
        try:
            for step in self.script:
                self.advanced += 1
                if isinstance(step, BaseException):
                    raise step
                yield step
            return {"i": self.i}
        except GeneratorExit:
            self.closed = True
            raise


def test_a_start_up_failure_dismisses_the_mates_at_once():
    failing = FakeNode(0, [DECLARED, ValueError("the law raised")])
    waiting = FakeNode(1, [DECLARED, READY] + [READY] * 1000)       # would wait on node 0's tokens
    with pytest.raises(ValueError, match="the law raised"):
        run_nodes(None, [failing, waiting])
    assert waiting.closed and waiting.dismissed
    assert waiting.advanced == 1            # declared only: not driven on after the failure


def test_a_failure_after_ready_lets_the_mates_end():
    failing = FakeNode(0, [DECLARED, READY, ValueError("mid-run")])
    other = FakeNode(1, [DECLARED, READY, READY, READY])
    with pytest.raises(ValueError, match="mid-run"):
        run_nodes(None, [failing, other])
    assert not other.closed and not other.dismissed
    assert other.advanced == 4


class HelloNode:
    def __init__(self, ready: bool, k: int):
        self.ready, self.k, self.hellos = (object() if ready else None), k, 0

    def _hello(self) -> None:
        self.hellos += 1


def test_a_waiting_node_repeats_its_ready_mates_hellos():
    me, ready, not_ready, granted = HelloNode(True, -1), HelloNode(True, -1), HelloNode(False, -1), HelloNode(True, 0)
    me.company = [me, ready, not_ready, granted]
    AgentNode._hellos(me)
    assert [n.hellos for n in me.company] == [1, 1, 0, 0]
    alone = HelloNode(True, -1)
    alone.company = []
    AgentNode._hellos(alone)
    assert alone.hellos == 1
