"""The exceptions of the distributed runtime.

Library code raises these; only ``cli/`` turns them into exit codes and one-line messages.
"""

from __future__ import annotations

from collections.abc import Sequence


class TransportError(RuntimeError):
    """Anything that goes wrong moving messages or keeping the processes of a run together."""


class CodecError(ValueError):
    """A payload that is not a well-formed message of the current schema."""


class LockstepTimeout(TransportError):
    """A message owed under the lock-step protocol did not arrive within the bounded wait."""

    def __init__(self, *, sender: str, receiver: str, tick: int, waited: float, what: str = "message"):
        self.sender, self.receiver, self.tick, self.waited = sender, receiver, tick, waited
        super().__init__(
            f"{what} from {sender} to {receiver} for tick {tick} did not arrive within {waited:.3g} s")


class StartupTimeout(TransportError):
    """Not every process of the run was present within the start-up wait."""

    def __init__(self, missing: Sequence[str], waited: float, hinted: Sequence[str] = ()):
        self.missing = list(missing)
        self.hinted = list(hinted)   # of those, the ones with a liveliness token but no Hello
        note = (f" ({', '.join(self.hinted)}: a liveliness token but no valid Hello; a token"
                " alone does not admit an agent)") if self.hinted else ""
        super().__init__(
            f"start-up: {', '.join(self.missing)} not present after {waited:.3g} s{note}")


class AgentLost(TransportError):
    """An agent disappeared (its liveliness token went, or its process exited) during a run."""

    def __init__(self, agent: int, tick: int | None, detail: str = "its liveliness token disappeared"):
        self.agent, self.tick = agent, tick
        when = "before tick 0" if tick is None else f"at tick {tick}"
        super().__init__(f"agent {agent} lost {when}: {detail}")


#: the first line of a traceback as Python prints it
TRACEBACK_HEAD = "Traceback (most recent call last):"


class AgentFailed(TransportError):
    """An agent reported an error of its own (for instance a lock-step timeout it saw).

    ``reason``: its first line. An exception of the agent's law also sends the law's own
    frames and the whole traceback after it (``results/failure.py`` ``fault_reason``), kept as
    ``frames`` and ``traceback`` ('' otherwise); ``error_file``: where the run directory keeps
    that traceback, once written (``error.txt``)."""

    def __init__(self, agent: int, tick: int | None, reason: str):
        summary, _, rest = reason.partition("\n")
        frames, head, tb = rest.partition(TRACEBACK_HEAD)
        self.agent, self.tick, self.reason = agent, tick, summary
        self.frames, self.traceback = frames, head + tb
        self.error_file: str | None = None
        super().__init__(self.headline())

    def headline(self) -> str:
        return f"agent {self.agent} failed at tick {self.tick}: {self.reason}"


class LawError(AgentFailed):
    """A follower's law raised, under either engine: ``agent``, ``tick`` (the tick it was
    running; None: its constructor), ``reason`` (``Type: message``), ``frames`` (the law's own, as Python prints
    them), ``traceback`` (the whole) and ``partial`` (the reference engine's record so far:
    ``results.rundir.PartialRecord``; None from a distributed run, whose coordinator keeps it)."""

    partial: object = None

    def headline(self) -> str:
        when = "before tick 0" if self.tick is None else f"at tick {self.tick}"
        return f"agent {self.agent}'s law raised {when}: {self.reason}"


class CoordinatorLost(TransportError):
    """The coordinator disappeared or stopped the run; raised inside agent processes."""


class NeighbourLost(CoordinatorLost):
    """Inside an agent: a neighbour it listens to vanished mid-run. The coordinator ends the
    run (it sees the loss too); the agent hands over its record and leaves, without a Fault."""


class RunAborted(TransportError):
    """The run was stopped from outside (Ctrl-C, SIGTERM) or by the coordinator with a reason."""
