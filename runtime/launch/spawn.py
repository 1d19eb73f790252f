"""Typed spawn specs of the launcher's agent processes, and the loop of a process with several.

A ``NodeSpec`` is everything one follower's node needs besides the scenario; a
``ProcessSpec`` is what one spawned process runs: one node (one process per follower) or
several (scale mode), with the scenario they share. ``multiprocessing`` pickles the spec
through the pipe it opens to the new interpreter (the run secret travels only there).
"""

from __future__ import annotations

import ctypes
import os
import signal
from collections.abc import Callable
from dataclasses import dataclass, field

from zenform.runtime.errors import TransportError
from zenform.runtime.launch.options import Credentials
from zenform.runtime.lockstep.node import AgentNode
from zenform.runtime.lockstep.options import ClockOptions, NodeOptions
from zenform.runtime.recording.options import RecordingOptions
from zenform.runtime.transport.bus import Planes, Transport

#: where a node meets the others: one endpoint, a list, or a list per traffic plane
Endpoints = str | list[str] | dict[str, list[str] | str | None] | None


@dataclass(frozen=True)
class NodeSpec:
    """One follower of a run: its ``index``, the run's ``credentials`` (a run id set), law
    (``agent_factory``; None: the scenario's) and ``clock``; where it meets the others
    (``mode``, ``connect``, ``listen``) and its part of a rerun recording (``recording``)."""

    index: int
    credentials: Credentials
    agent_factory: Callable | str | None = None
    clock: ClockOptions = field(default_factory=ClockOptions)
    mode: str = "client"
    connect: Endpoints = None
    listen: Endpoints = None
    recording: RecordingOptions | None = None

    def node(self, scenario, open_bus: Callable[[], Transport | Planes]) -> AgentNode:
        """The node on the transports ``open_bus()`` opens (one per traffic plane, ``bus.Planes``)."""
        run_id, recording = self.credentials.id, self.recording
        recorder = None if recording is None else (lambda: recording.agent_recorder(scenario, self.index, run_id))
        options = NodeOptions(self.clock.sync, self.clock.timeouts, self.mode == "client")
        return AgentNode(scenario, self.index, open_bus, run_id=run_id, secret=self.credentials.secret,
                         agent_factory=self.agent_factory, options=options, recorder=recorder)


@dataclass
class ProcessSpec:
    """What one spawned process runs: ``nodes`` (several: scale mode) of ``scenario``."""

    scenario: object = field(repr=False)
    nodes: list[NodeSpec]
    die_with_parent: bool = True


def die_with_parent() -> None:
    """Linux: have the kernel send SIGTERM to this process when its parent dies."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() == 1:
            os.kill(os.getpid(), signal.SIGTERM)
    except OSError:
        pass


def run_nodes(scenario, nodes: list[AgentNode]) -> dict[int, dict]:
    """Drive ``nodes`` round-robin over their ``phases`` in this one thread: every node
    does its tick k before any does k + 1, as the lock-step asks, and no thread hand-off
    or GIL contention between them. Returns each node's counters; if any raised, the
    others go on until they end (the coordinator stops them) and the first failure (a
    ``TransportError`` preferred) is raised."""
    out: dict[int, dict] = {}
    errors: list[tuple[int, BaseException]] = []
    running = {node.i: node.phases() for node in nodes}
    try:
        while running:
            for i, phases in list(running.items()):
                try:
                    next(phases)
                except StopIteration as done:
                    out[i] = done.value
                    del running[i]
                except Exception as exc:  # noqa: BLE001 - reported once all have ended
                    errors.append((i, exc))
                    del running[i]
    finally:
        for phases in running.values():      # interrupted: every node's finally runs
            phases.close()
    if errors:
        errors.sort(key=lambda e: (not isinstance(e[1], TransportError), e[0]))
        raise errors[0][1]
    return out
