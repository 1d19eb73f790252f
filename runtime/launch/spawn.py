"""Typed spawn specs and the targets of the launcher's agent processes.

A ``NodeSpec`` is everything one follower's node needs besides the scenario; a
``ProcessSpec`` is what one spawned process runs: one node (one process per follower) or
several (scale mode), with the scenario they share. ``multiprocessing`` pickles the spec
through the pipe it opens to the new interpreter (the run secret travels only there).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass, field, fields

from zenform.runtime.wire import protocol
from zenform.runtime.errors import TransportError
from zenform.runtime.lockstep.node import AgentNode


@dataclass
class NodeSpec:
    """One follower of a run: its index, where it connects, and the run's shared options."""

    index: int
    run_id: str
    connect: str | list[str] | None = None
    listen: str | list[str] | None = None
    mode: str = "client"
    secret: bytes | None = field(default=None, repr=False)
    agent_factory: Callable | str | None = None
    wait_timeout: float = protocol.WAIT_TIMEOUT
    startup_timeout: float = protocol.STARTUP_TIMEOUT
    recording: dict | None = None
    sync: str = protocol.COORDINATOR

    def node(self, scenario, open_bus: Callable | None = None) -> AgentNode:
        """The node on ``open_bus()`` (default: a Zenoh session of ``mode``)."""
        if open_bus is None:
            from zenform.runtime.transport.zenoh_transport import open_planes

            def open_bus():      # one Zenoh session per traffic plane (``bus.Planes``)
                return open_planes(self.mode, listen=self.listen, connect=self.connect)

        def recorder():
            return open_recorder(self.recording, scenario, self.index, self.run_id)

        return AgentNode(scenario, self.index, open_bus, run_id=self.run_id, secret=self.secret,
                         agent_factory=self.agent_factory, wait_timeout=self.wait_timeout,
                         startup_timeout=self.startup_timeout, client=self.mode == "client",
                         recorder=recorder if self.recording else None, sync=self.sync)


@dataclass
class ProcessSpec:
    """What one spawned process runs: ``nodes`` (several: scale mode) of ``scenario``."""

    scenario: object = field(repr=False)
    nodes: list[NodeSpec]
    die_with_parent: bool = True

    @classmethod
    def from_options(cls, options: dict) -> ProcessSpec:
        """From the untyped form ``{"scenario", "index", <NodeSpec fields>, "die_with_parent"}``."""
        options = dict(options)
        scenario, die = options.pop("scenario"), options.pop("die_with_parent", False)
        names = {f.name for f in fields(NodeSpec)}
        unknown = set(options) - names
        if unknown:
            raise TypeError(f"unknown agent option(s): {', '.join(sorted(unknown))}")
        return cls(scenario, [NodeSpec(**options)], die)


def open_recorder(recording: dict | None, scenario, i: int, run_id: str):
    """An ``AgentRecorder`` for ``recording`` = {"rrd": PART_FILE} or {"connect": URL}
    (optional "stride", "trail"), or None. Imports rerun only here (analytics off first, by
    importing ``zenform.runtime.recording``); a failure warns and the agent runs unrecorded."""
    if not recording:
        return None
    try:
        from zenform.runtime import recording as rec_mod
        stream = rec_mod.open_stream(run_id, rrd=recording.get("rrd"), connect=recording.get("connect"))
        return rec_mod.AgentRecorder(stream, scenario, i,
                                     stride=int(recording.get("stride", rec_mod.DEFAULT_STRIDE)),
                                     trail=float(recording.get("trail", rec_mod.DEFAULT_TRAIL)),
                                     flush_timeout=None if recording.get("rrd") else 3.0)
    except Exception as exc:  # noqa: BLE001 - visualisation never stops a run
        import warnings
        warnings.warn(f"agent {i}: rerun recording disabled: {type(exc).__name__}: {exc}", RuntimeWarning)
        return None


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


def agent_main(spec: ProcessSpec | dict) -> None:
    """Target of a spawned agent process: its nodes, until the coordinator stops them."""
    if isinstance(spec, dict):
        spec = ProcessSpec.from_options(spec)
    if spec.die_with_parent:
        die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher decides; it terminates us
    try:
        nodes = [n.node(spec.scenario) for n in spec.nodes]
        if len(nodes) == 1:
            nodes[0].run()
        else:
            run_nodes(spec.scenario, nodes)
    except TransportError as exc:
        print(f"zenform agent: {exc}", file=sys.stderr)
        sys.exit(3)
