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
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from zenform.agents.group_step import group_stepper
from zenform.runtime.errors import TransportError
from zenform.runtime.launch.options import Credentials
from zenform.runtime.lockstep.node import GATHERED, READY, AgentNode
from zenform.runtime.lockstep.options import ClockOptions, NodeOptions
from zenform.runtime.recording.options import RecordingOptions
from zenform.runtime.results.code_hash import CodeHashes
from zenform.runtime.transport.bus import PLANES, Planes, Transport

#: where a node meets the others: one endpoint, a list, or a list per traffic plane
Endpoints = str | list[str] | dict[str, list[str] | str | None] | None


@dataclass(frozen=True)
class NodeSpec:
    """One follower of a run: its ``index``, the run's ``credentials`` (a run id set), law
    (``agent_factory``; None: the scenario's) and ``clock``; where it meets the others
    (``mode``, ``connect``, ``listen``), its part of a rerun recording (``recording``) and the
    code it must run (``code``: the launcher's hashes, checked before the node starts)."""

    index: int
    credentials: Credentials
    agent_factory: Callable | str | None = None
    clock: ClockOptions = field(default_factory=ClockOptions)
    mode: str = "client"
    connect: Endpoints = None
    listen: Endpoints = None
    recording: RecordingOptions | None = None
    code: CodeHashes | None = None      # the code hashes it must run (None: not checked)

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


def _per_plane(value: Endpoints) -> dict[str, list[str]]:
    """``value`` as ``{plane: [endpoint, ...]}`` (one value for both planes: both get it)."""
    def listed(v) -> list[str]:
        return [] if v is None else [v] if isinstance(v, str) else list(v)
    if isinstance(value, dict):
        return {p: listed(value.get(p)) for p in PLANES}
    return {p: listed(value) for p in PLANES}


def shared_endpoints(specs: list[NodeSpec]) -> tuple[Endpoints, Endpoints]:
    """Where the sessions one process shares among the followers ``specs`` listen and
    connect: their own values when all agree (through routers), else per plane the union of
    their listening endpoints and of where they connect, less those it listens on itself
    (followers of one process meet inside its sessions)."""
    first = specs[0]
    if all(s.listen == first.listen and s.connect == first.connect for s in specs):
        return first.listen, first.connect
    listen: dict[str, list[str]] = {p: [] for p in PLANES}
    connect: dict[str, list[str]] = {p: [] for p in PLANES}
    for s in specs:
        for p, es in _per_plane(s.listen).items():
            listen[p] += [e for e in es if e not in listen[p]]
        for p, es in _per_plane(s.connect).items():
            connect[p] += [e for e in es if e not in connect[p]]
    for p in PLANES:
        connect[p] = [e for e in connect[p] if e not in listen[p]]
    return dict(listen), dict(connect)


def die_with_parent() -> None:
    """Linux: have the kernel send SIGTERM to this process when its parent dies."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() == 1:
            os.kill(os.getpid(), signal.SIGTERM)
    except OSError:
        pass


class GroupDriver:
    """Steps the nodes of one process as one group once all of them have gathered the same
    tick (``node.GATHERED``): one call of ``group_step.group_stepper`` for all (the paper's
    law on lanes, or a plug-in law's group hook), each node then sent its outcome. Where no
    group applies (one node, a recorder, a law without a hook, the nodes apart) each node
    steps alone. The group's compute time is shared out evenly among the nodes' counters."""

    def __init__(self, nodes: list[AgentNode]):
        self.nodes = list(nodes)
        self.stepper: Callable | None = None
        self.tried = False

    def _stepper(self) -> Callable | None:
        if not self.tried:          # the agents exist once the nodes have started
            self.tried = True
            if len(self.nodes) > 1 and all(n.rec is None for n in self.nodes):
                self.stepper = group_stepper([n.agent for n in self.nodes])
        return self.stepper

    def step(self, gathered: set[int]) -> tuple[dict[int, bool], dict[int, BaseException]]:
        """The outcomes to send the ``gathered`` nodes (none: they step alone) and the
        exceptions to throw into them (a law that failed in the group step)."""
        nodes = self.nodes
        if len(gathered) != len(nodes) or len({n.k for n in nodes}) != 1 or self._stepper() is None:
            return {}, {}
        assert self.stepper is not None
        t0 = time.perf_counter()
        try:
            fired = self.stepper(nodes[0].k, [n.held() for n in nodes])
        except Exception as exc:  # noqa: BLE001 - the law's failure, raised in its node(s)
            who = [n for n in nodes if n.i == getattr(exc, "agent", None)] or nodes
            return {n.i: False for n in nodes if n not in who}, {n.i: exc for n in who}
        share = (time.perf_counter() - t0) / len(nodes)
        for n in nodes:
            n.c.compute_s += share
        return {n.i: bool(f) for n, f in zip(nodes, fired, strict=True)}, {}


def run_nodes(scenario, nodes: list[AgentNode], group: bool = False) -> dict[int, dict]:
    """Drive ``nodes`` round-robin over their ``phases`` in this one thread: every node
    does its tick k before any does k + 1, as the lock-step asks, and no thread hand-off
    or GIL contention between them; with ``group`` the nodes that gathered a tick are
    stepped as one (``GroupDriver``). Returns each node's counters; if any raised, the
    others go on until they end (the coordinator stops them) and the first failure (a
    ``TransportError`` preferred) is raised. A node failing in its start-up (before
    ``READY``: its law, its tokens) ends them all at once: without its tokens and its
    ``Hello`` no run starts, and its mates would wait for them one after the other; they
    are closed without record or ``Fault`` (``AgentNode.dismissed``) and its failure raised."""
    out: dict[int, dict] = {}
    errors: list[tuple[int, BaseException]] = []
    running = {node.i: node.phases() for node in nodes}
    nodes_by_i = {node.i: node for node in nodes}
    driver = GroupDriver(nodes) if group and len(nodes) > 1 else None
    sends: dict[int, bool] = {}
    throws: dict[int, BaseException] = {}
    ready: set[int] = set()
    early = False                       # a node failed in its start-up
    try:
        while running and not early:
            gathered: set[int] = set()
            for i, phases in list(running.items()):
                try:
                    phase = phases.throw(throws.pop(i)) if i in throws else phases.send(sends.pop(i, None))
                except StopIteration as done:
                    out[i] = done.value
                    del running[i]
                except Exception as exc:  # noqa: BLE001 - reported once all have ended
                    errors.append((i, exc))
                    del running[i]
                    early = i not in ready
                    if early:
                        break
                else:
                    if phase == GATHERED:
                        gathered.add(i)
                    elif phase == READY:
                        ready.add(i)
            if driver is not None and gathered:
                sends, throws = driver.step(gathered)
    finally:
        for i, phases in running.items():      # interrupted: every node's finally runs
            nodes_by_i[i].dismissed = early
            phases.close()
    if errors:
        errors.sort(key=lambda e: (not isinstance(e[1], TransportError), e[0]))
        raise errors[0][1]
    return out
