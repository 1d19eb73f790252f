"""The agent processes of a run on this machine: started from typed specs, watched, reaped.

Every follower runs in its own process, or in scale mode every group of K followers does.
The process target is ``agent_process.agent_main``, in a fork of the agents' fork server
(``agent_server``) or else a spawned interpreter, neither of which imports the caller's
``__main__`` (``agent_server.main_left_out``). A process that exits before the run is
over is reported to the coordinator (``AgentLost``). At the end every process is reaped: a
grace period, then SIGTERM, then SIGKILL.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import threading
import time
from collections.abc import Callable

from zenform.runtime.errors import AgentLost
from zenform.runtime.launch import agent_server
from zenform.runtime.launch.agent_process import agent_main
from zenform.runtime.launch.spawn import NodeSpec, ProcessSpec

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


def reap_processes(procs: list, *, grace: float) -> None:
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

    def __init__(self, scenario, per: int, spec: Callable[[int], NodeSpec], processes: list[dict],
                 indices: list[int] | None = None):
        """``per`` followers in each process (of ``indices``; default all), follower i's node
        as ``spec(i)``; each process started is listed in ``processes`` (the manifest's)."""
        self.scenario, self.per, self.spec, self.processes = scenario, per, spec, processes
        indices = list(range(int(scenario.n_followers))) if indices is None else list(indices)
        self.groups = [indices[s:s + per] for s in range(0, len(indices), per)]
        self.procs: list = []
        self.monitor: ChildMonitor | None = None

    def start(self, coord) -> None:
        ctx = agent_server.context() if self.fork_server else mp.get_context("spawn")
        env = dict(os.environ)
        for group in self.groups:
            name = f"zenform-agent-{group[0]}" if self.per == 1 else f"zenform-agents-{group[0]}-{group[-1]}"
            specs = [self.spec(i) for i in group]
            p = ctx.Process(target=agent_server.entry, name=name,
                            args=(agent_main, (ProcessSpec(self.scenario, specs),), env, agent_server.Stdio()))
            # the caller's __main__ (a script, a notebook) only for a factory that lives there
            with agent_server.main_left_out(not agent_server.defined_in_main(specs[0].agent_factory)):
                p.start()
            self.procs.append(p)
            self.processes.append(self.entry(specs, p.pid))
        self.monitor = ChildMonitor(self.procs, coord, self.groups)
        self.monitor.start()

    def entry(self, specs: list[NodeSpec], pid: int | None) -> dict:
        """The manifest's entry for the process of ``specs`` (with their listening endpoints)."""
        if self.per == 1:
            s = specs[0]
            return {"role": "agent", "index": s.index, "pid": pid, **({"endpoint": s.listen} if s.listen else {})}
        entry: dict[str, object] = {"role": "agents", "indices": [s.index for s in specs], "pid": pid}
        if specs[0].listen is not None:
            entry["endpoints"] = [s.listen for s in specs]
        return entry

    def pids(self) -> dict[int, int]:
        """Each follower's process id."""
        return {i: p.pid for group, p in zip(self.groups, self.procs, strict=True) for i in group}

    def kill_crashed(self, a: int, k: int) -> dict:
        """Fault injection: the agent's crash is a real SIGKILL of its process (one process
        per agent: scale mode refuses crash faults)."""
        p = self.procs[next(q for q, group in enumerate(self.groups) if a in group)]
        assert self.monitor is not None, "a crash comes while the run is on: after start()"
        self.monitor.expected.add(a)
        os.kill(p.pid, signal.SIGKILL)
        join(p, 5.0)                        # the child monitor may be reading it too
        for entry in self.processes:
            if entry.get("role") == "agent" and entry.get("index") == a:
                entry.update(crashed=True, killed_at_tick=k, signal="SIGKILL")
        return {"pid": p.pid, "signal": "SIGKILL", "exitcode": p.exitcode}

    def reap(self, ok: bool) -> None:
        if self.monitor is not None:
            self.monitor.stop.set()
        reap_processes(self.procs, grace=REAP_GRACE if ok else 0.0)
