"""One follower's seat in one run: what every part of an agent node is built with."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from zenform.runtime.wire import codec


@dataclass(frozen=True)
class Seat:
    """Follower ``index`` of run ``run_id``: the run's ``codec`` (seals, opens and counts
    rejections), its length ``n_ticks`` and the wait for any one message once the run has
    started (``wait``, s)."""

    run_id: str
    index: int
    codec: codec.Codec
    n_ticks: int
    wait: float

    @property
    def me(self) -> str:
        """How messages and errors name this follower."""
        return f"agent {self.index}"


class Recorder(Protocol):
    """What a node tells its live recording (``recording.live.AgentRecorder``)."""

    def broadcast(self, k: int) -> None: ...

    def received(self, j: int, sent_tick: int, position, dropped: bool) -> None: ...

    def maybe_flush(self, agent, k: int) -> None: ...

    def finish(self, agent, k: int) -> None: ...
