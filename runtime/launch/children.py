"""The agent processes of a run on this machine: spawned from typed specs, watched, reaped.

Every follower (or, in scale mode, every group of K followers) runs in its own process
whose target is ``spawn.agent_main``: a fork of the agents' fork server, which imported
numpy, numba and the kernel once and never Zenoh (``agent_server``; ``prestart()`` starts
it early), or else a fresh interpreter (``multiprocessing`` "spawn"); never a fork of a
process holding a Zenoh session. A process that exits before the run is over
is reported to the coordinator (``AgentLost``); at the end every process is reaped: a grace
period, then SIGTERM, then SIGKILL.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import threading
import time

from zenform.runtime.launch import agent_server
from zenform.runtime.errors import AgentLost
from zenform.runtime.launch.spawn import NodeSpec, ProcessSpec, agent_main

TERMINATE_GRACE = 2.0   # SIGTERM -> SIGKILL; with the final join this stays within 5 s
REAP_GRACE = 3.0        # after a clean run, how long the agents get to exit by themselves

#: One reader at a time of a process's exit status: a fork-server child's status comes down a
#: pipe (its sentinel) that ``join``/``exitcode`` read; two threads reading it at once (the
#: child monitor and a crash's kill) leave one with EOF, which multiprocessing reports as
#: exit code 255 instead of the -9 of the SIGKILL.
STATUS_LOCK = threading.Lock()


def join(p, timeout: float) -> int | None:
    """``p.join(timeout)`` then ``p.exitcode``, one thread at a time (``STATUS_LOCK``)."""
    with STATUS_LOCK:
        p.join(timeout=timeout)
        return p.exitcode


def prestart() -> bool:
    """Start the agents' fork server now, so that its imports overlap the caller's own work
    (loading the scenario, opening the router); True if agents will be forked from it."""
    return agent_server.prestart()


def _reap(procs: list, *, grace: float) -> None:
    """Wait up to ``grace`` s for the processes to exit, then SIGTERM, then SIGKILL."""
    deadline = time.monotonic() + grace
    for p in procs:
        p.join(timeout=max(0.0, deadline - time.monotonic()))
    alive = [p for p in procs if p.is_alive()]
    for p in alive:
        p.terminate()
    deadline = time.monotonic() + TERMINATE_GRACE
    for p in alive:
        p.join(timeout=max(0.0, deadline - time.monotonic()))
    for p in alive:
        if p.is_alive():
            p.kill()
    for p in alive:
        p.join(timeout=1.0)


class ChildMonitor(threading.Thread):
    """Reports an agent process that exits before the run is over to the coordinator."""

    def __init__(self, procs: list, coordinator, hosted: list[list[int]] | None = None):
        super().__init__(name="zenform-child-monitor", daemon=True)
        self.procs, self.coordinator = procs, coordinator
        self.hosted = hosted or [[i] for i in range(len(procs))]   # agent indices per process
        self.stop = threading.Event()
        self.expected: set[int] = set()     # killed on purpose (fault injection: a crash)

    def run(self) -> None:
        pending = {p.sentinel: (q, p) for q, p in enumerate(self.procs)}
        while pending and not self.stop.is_set():
            for s in mp.connection.wait(list(pending), timeout=0.1):
                q, p = pending.pop(s)
                join(p, 1.0)
                lost = [i for i in self.hosted[q] if i not in self.expected]
                if not self.stop.is_set() and lost:
                    also = f" (hosting agents {', '.join(map(str, self.hosted[q]))})" if len(self.hosted[q]) > 1 else ""
                    self.coordinator.fail(AgentLost(
                        lost[0], self.coordinator.tick,
                        f"its process (pid {p.pid}){also} exited with code {p.exitcode}"))


class AgentProcesses:
    """The agent processes of one run: spawned from typed specs, watched, killed on a crash."""

    #: fork the agents from the fork server (``agent_server``) when it is current; False:
    #: spawn them, so that they are this process's own children
    fork_server = True

    def __init__(self, scenario, top, per: int, node: dict, live):
        """``top``: the launcher's topology (``agent_connect``, ``agent_listen``,
        ``processes``); ``node``: the ``NodeSpec`` fields all agents share."""
        self.scenario, self.top, self.per, self.node, self.live = scenario, top, per, node, live
        n = int(scenario.n_followers)
        self.groups = [list(range(s, min(s + per, n))) for s in range(0, n, per)]
        self.procs: list = []
        self.monitor: ChildMonitor | None = None

    def spec(self, i: int) -> NodeSpec:
        rec = self.live.agent_spec(i) if self.live is not None else None
        return NodeSpec(i, connect=self.top.agent_connect[i], listen=self.top.agent_listen[i],
                        recording=rec, **self.node)

    def start(self, coord) -> None:
        ctx = agent_server.context() if self.fork_server else mp.get_context("spawn")
        env = dict(os.environ)
        for group in self.groups:
            name = f"zenform-agent-{group[0]}" if self.per == 1 else f"zenform-agents-{group[0]}-{group[-1]}"
            spec = ProcessSpec(self.scenario, [self.spec(i) for i in group])
            p = ctx.Process(target=agent_server.entry, args=(agent_main, (spec,), env, agent_server.Stdio()),
                            name=name)
            p.start()
            self.procs.append(p)
            self.top.processes.append(self.entry(group, p.pid))
        self.monitor = ChildMonitor(self.procs, coord, self.groups)
        self.monitor.start()

    def entry(self, group: list[int], pid: int) -> dict:
        listen = self.top.agent_listen
        if self.per == 1:
            i = group[0]
            return {"role": "agent", "index": i, "pid": pid, **({"endpoint": listen[i]} if listen[i] else {})}
        entry = {"role": "agents", "indices": group, "pid": pid}
        if listen[group[0]] is not None:
            entry["endpoints"] = [listen[i] for i in group]
        return entry

    def kill_crashed(self, a: int, k: int) -> dict:
        """Fault injection: the agent's crash is a real SIGKILL of its process (one process
        per agent: scale mode refuses crash faults)."""
        p = self.procs[a]
        self.monitor.expected.add(a)
        os.kill(p.pid, signal.SIGKILL)
        join(p, 5.0)                        # the child monitor may be reading it too
        for entry in self.top.processes:
            if entry.get("role") == "agent" and entry.get("index") == a:
                entry.update(crashed=True, killed_at_tick=k, signal="SIGKILL")
        return {"pid": p.pid, "signal": "SIGKILL", "exitcode": p.exitcode}

    def reap(self, ok: bool) -> None:
        if self.monitor is not None:
            self.monitor.stop.set()
        _reap(self.procs, grace=REAP_GRACE if ok else 0.0)
