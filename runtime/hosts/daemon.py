"""``zenform host``: one long-running daemon per machine that hosts the followers of runs.

The daemon joins the router as a client, declares ``zenform/_hosts/<name>/alive`` and
waits. For each ``Assign`` it checks the launcher's version and agent code (``identity``),
its own capacity and the run id. It then rebuilds the scenario and starts the agent processes
as ``zenform run`` does on one machine. While a run lives it reports agents that exit and
performs crash faults. When the launcher's lease token goes, it reaps that run's processes.
docs/multi-host.md.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable

from zenform.agents import group_step
from zenform.agents.agent import FollowerAgent
from zenform.agents.contract import PAPER_LAW
from zenform.agents.scenario import scenario_from_dict
from zenform.runtime.engine.factory import agent_factory_for, warm_kernel_cache
from zenform.runtime.hosts import identity as host_identity
from zenform.runtime.hosts.plane import (
    Accepted,
    Assign,
    Exited,
    HostCodec,
    HostKeys,
    HostRejected,
    Info,
    Kill,
    Killed,
    Probe,
    Refused,
    host_key,
    run_secret,
)
from zenform.runtime.launch.children import TERMINATE_GRACE, AgentProcesses, reap_processes
from zenform.runtime.launch.launcher import check_agents_per_process
from zenform.runtime.launch.options import Credentials
from zenform.runtime.launch.spawn import NodeSpec
from zenform.runtime.lockstep.options import ClockOptions, Timeouts
from zenform.runtime.results.code_hash import CodeHashes, code_hashes_for
from zenform.runtime.results.code_hash import mismatch as code_mismatch
from zenform.runtime.transport.bus import Publisher
from zenform.runtime.transport.zenoh_transport import ZenohTransport
from zenform.runtime.wire import protocol
from zenform.runtime.wire.keys import check_run_id

LEASE_WAIT = 10.0     # how long an assigned run may wait for its launcher's lease token
POLL = 0.02


class HostedProcesses(AgentProcesses):
    """The agent processes of one run on this host: ``indices`` only, K per process."""

    #: spawned, not forked from ``agent_server``'s fork server: the daemon's own children,
    #: so that its death (even a SIGKILL) takes them down (``PR_SET_PDEATHSIG``) at once
    fork_server = False

    def all_exited(self) -> bool:
        return bool(self.procs) and all(p.exitcode is not None for p in self.procs)


class _Reporter:
    """What ``ChildMonitor`` reports to: an agent process that exited goes to the launcher."""

    tick = None

    def __init__(self, daemon: HostDaemon, run_id: str):
        self.daemon, self.run_id = daemon, run_id

    def fail(self, exc) -> None:
        detail = str(exc).split(": ", 1)[-1]     # AgentLost: "agent i lost ...: <detail>"
        self.daemon.send(Exited(self.daemon.name, self.run_id, int(getattr(exc, "agent", -1)), detail))


class HostedRun:
    """One run's followers on this host."""

    def __init__(self, run_id: str, indices: list[int]):
        self.run_id, self.indices = run_id, indices
        self.procs: HostedProcesses | None = None
        self.assigned = time.monotonic()
        self.lease_seen = False
        self.ending = False


class HostDaemon:
    """The daemon on one open transport (``bus.Transport``); ``serve(stop)`` runs it."""

    def __init__(self, bus, *, name: str, connect, capacity: int, secret: bytes | None = None,
                 log: Callable[[str], None] | None = None, identity: host_identity.Identity | None = None):
        self.bus, self.name, self.connect, self.capacity = bus, name, connect, int(capacity)
        self.keys = HostKeys(name)
        self.key = host_key(secret)
        self.codec = HostCodec(self.key, name)
        self.log = log or (lambda text: None)
        self._identity = identity          # None: the installed code, hashed at each question
        self.runs: dict[str, HostedRun] = {}
        self.seen: set[str] = set()        # run ids ever assigned: a replayed Assign is refused
        self.leases: set[str] = set()
        self._lock = threading.Lock()
        self._out: Publisher | None = None
        self._spawn_q: queue.Queue = queue.Queue()     # prepared runs, spawned by the loop's thread

    @property
    def identity(self) -> host_identity.Identity:
        return self._identity or host_identity.identity()

    def send(self, msg) -> None:
        assert self._out is not None, "serve() opens the outbox before anything is sent"
        self._out.put(self.codec.encode(msg))

    def busy(self) -> int:
        with self._lock:
            return sum(len(r.indices) for r in self.runs.values())

    # --- the loop ---------------------------------------------------------------------

    def serve(self, stop: threading.Event, on_ready: Callable[[], None] | None = None) -> None:
        inbox = self.bus.subscriber(self.keys.inbox)
        self._out = self.bus.publisher(self.keys.outbox)
        leases = self.bus.presence(self.keys.all_leases)
        token = self.bus.token(self.keys.alive)     # after the subscriber: present = listening
        if on_ready is not None:
            on_ready()
        try:
            while not stop.is_set():
                busy = self._poll_leases(leases) | self._poll_inbox(inbox) | self._spawn()
                self._check_runs()
                if not busy:
                    stop.wait(POLL)
        finally:
            token.undeclare()
            self._stop_all()
            leases.undeclare()
            inbox.undeclare()

    def _poll_inbox(self, inbox) -> bool:
        payload = inbox.try_recv()
        if payload is None:
            return False
        try:
            msg = self.codec.decode(payload)
        except HostRejected as exc:
            self.codec.reject(exc.kind)
            return True
        if isinstance(msg, Probe):
            me = self.identity
            self.send(Info(self.name, msg.nonce, self.capacity, me.version, me.code_hash, self.busy()))
        elif isinstance(msg, Assign):
            self._assign(msg)
        elif isinstance(msg, Kill):
            threading.Thread(target=self._kill, args=(msg,), daemon=True).start()
        else:
            self.codec.reject("unexpected")
        return True

    def _poll_leases(self, leases) -> bool:
        event = leases.try_recv()
        if event is None:
            return False
        key, alive = event
        run_id = self.keys.run_of_lease(key)
        if run_id is None:
            return True
        with self._lock:
            run = self.runs.get(run_id)
            if alive:
                self.leases.add(run_id)
                if run is not None:
                    run.lease_seen = True
            else:
                self.leases.discard(run_id)
        if not alive and run is not None:
            self._end(run, "the launcher's lease went (run over or launcher gone)")
        return True

    def _check_runs(self) -> None:
        now = time.monotonic()
        with self._lock:
            runs = list(self.runs.values())
        for run in runs:
            if not run.lease_seen and run.run_id in self.leases:
                run.lease_seen = True
            if not run.lease_seen and now - run.assigned > LEASE_WAIT:
                self._end(run, f"no lease from the launcher within {LEASE_WAIT:.0f} s")
            elif run.procs is not None and run.procs.all_exited():
                self._end(run, "every agent process exited")

    # --- a run --------------------------------------------------------------------------

    def _refusal(self, msg: Assign) -> str | None:
        theirs = host_identity.Identity(msg.version, msg.code_hash)
        why = host_identity.mismatch(self.identity, theirs, me=f"host {self.name}", them="the launcher")
        if why is not None:
            return why
        why = self._code_refusal(msg)
        if why is not None:
            return why
        try:
            check_run_id(msg.run_id)
        except ValueError as exc:
            return str(exc)
        if msg.run_id in self.seen:
            return f"run id {msg.run_id} was assigned here before (a replay?)"
        if not msg.indices or not all(type(i) is int and i >= 0 for i in msg.indices):
            return "no followers (or bad indices) to host"
        free = self.capacity - self.busy()
        if len(msg.indices) > free:
            return f"{len(msg.indices)} followers asked, room for {free} (capacity {self.capacity})"
        return None

    def _code_refusal(self, msg: Assign) -> str | None:
        """Why the law this host would run is not the launcher's (``code_hash.mismatch``), or None."""
        theirs = CodeHashes.from_dict(msg.code)
        if theirs is None:
            return "the launcher sent no code hashes (another zenform?)"
        agent = msg.scenario.get("agent") if isinstance(msg.scenario, dict) else None
        spec = agent.get("class") if isinstance(agent, dict) else None
        mine = code_hashes_for(spec if isinstance(spec, str) and spec else PAPER_LAW)
        return code_mismatch(theirs, mine, me="the launcher", them=f"host {self.name}")

    def _assign(self, msg: Assign) -> None:
        why = self._refusal(msg)
        if why is not None:
            self.log(f"refused run {msg.run_id}: {why}")
            self.send(Refused(self.name, msg.run_id, why))
            return
        run = HostedRun(msg.run_id, list(msg.indices))
        with self._lock:
            self.seen.add(msg.run_id)
            self.runs[msg.run_id] = run
        threading.Thread(target=self._prepare, args=(run, msg), name=f"zenform-host-{msg.run_id}",
                         daemon=True).start()

    def _prepare(self, run: HostedRun, msg: Assign) -> None:
        """On a worker thread: build the scenario and compile the kernel (and, for groups of
        the paper's law, the group step) once; then the loop's thread spawns (``_spawn``), or ``Refused``."""
        try:
            scenario = scenario_from_dict(msg.scenario, source=f"run {msg.run_id}'s scenario")
            if max(run.indices) >= scenario.n_followers:
                raise ValueError(f"follower {max(run.indices)} is not in a scenario of {scenario.n_followers}")
            opts = msg.options
            per = check_agents_per_process(scenario, opts.get("agents_per_process"))
            credentials = Credentials(msg.run_id, run_secret(self.key, msg.run_id, msg.nonce))
            clock = ClockOptions(str(opts.get("sync", protocol.DEFAULT_SYNC)),
                                 Timeouts(float(opts.get("startup_timeout", protocol.MULTIHOST_STARTUP_TIMEOUT)),
                                          float(opts.get("wait_timeout", protocol.WAIT_TIMEOUT))))

            expected = CodeHashes.from_dict(msg.code)

            def spec(i: int) -> NodeSpec:
                return NodeSpec(i, credentials, None, clock, "client", connect=self.connect, code=expected)

            warm_kernel_cache(None, scenario)
            if per > 1 and agent_factory_for(None, scenario) is FollowerAgent:
                group_step.warm(scenario)       # the groups' step, compiled once here, loaded by each process
            self._spawn_q.put((run, HostedProcesses(scenario, per, spec, [], run.indices)))
        except Exception as exc:  # noqa: BLE001 - a bad assignment is refused, the daemon goes on
            self._refuse(run, exc)

    def _refuse(self, run: HostedRun, exc: BaseException) -> None:
        reason = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        self.log(f"refused run {run.run_id}: {reason}")
        with self._lock:
            self.runs.pop(run.run_id, None)
        self.send(Refused(self.name, run.run_id, reason))

    def _spawn(self) -> bool:
        """On the loop's thread, which lives as long as the daemon: the agents' parent-death
        signal (``PR_SET_PDEATHSIG``) follows the thread that spawned them, so a worker
        thread that ends must not be it."""
        try:
            run, procs = self._spawn_q.get_nowait()
        except queue.Empty:
            return False
        try:
            with self._lock:
                if run.ending:
                    return True
                run.procs = procs
                procs.start(_Reporter(self, run.run_id))
        except Exception as exc:  # noqa: BLE001 - e.g. no more processes: refused
            self._refuse(run, exc)
            return True
        pids = procs.pids()
        self.log(f"run {run.run_id}: hosting follower(s) {', '.join(map(str, run.indices))} "
                 f"(pids {', '.join(str(pids[i]) for i in run.indices)})")
        self.send(Accepted(self.name, run.run_id, pids))
        return True

    def _kill(self, msg: Kill) -> None:
        with self._lock:
            run = self.runs.get(msg.run_id)
        if run is None or run.procs is None or msg.index not in run.indices:
            self.codec.reject("unexpected")
            return
        info = run.procs.kill_crashed(msg.index, msg.tick)
        self.send(Killed(self.name, msg.run_id, msg.index,
                         {k: v for k, v in info.items() if isinstance(v, (int, str)) or v is None}))

    def _end(self, run: HostedRun, why: str) -> None:
        """Forget the run; its processes get a grace period, then SIGTERM, SIGKILL."""
        with self._lock:
            if run.ending:
                return
            run.ending = True
            self.runs.pop(run.run_id, None)
        self.log(f"run {run.run_id} ended here: {why}")
        if run.procs is not None:
            threading.Thread(target=run.procs.reap, args=(True,), daemon=True).start()

    def _stop_all(self) -> None:
        """Every agent of every run: SIGTERM now, SIGKILL after ``TERMINATE_GRACE``."""
        with self._lock:
            runs = list(self.runs.values())
            self.runs.clear()
            for run in runs:
                run.ending = True
        procs = [p for run in runs if run.procs is not None for p in run.procs.procs]
        for run in runs:
            if run.procs is not None and run.procs.monitor is not None:
                run.procs.monitor.stop.set()
        reap_processes(procs, grace=0.0)
        if procs:
            self.log(f"stopped {len(procs)} agent process(es) within {TERMINATE_GRACE:.0f} s")


def serve_host(*, name: str, connect, capacity: int, secret: bytes | None = None,
               stop: threading.Event | None = None, on_ready: Callable[[], None] | None = None,
               log: Callable[[str], None] | None = None,
               identity: host_identity.Identity | None = None) -> None:
    """``zenform host``: a client session on ``connect`` and the daemon, until ``stop``.

    The session is opened on a helper thread: a client keeps trying to reach its router
    (``connect/timeout_ms = -1``) inside Zenoh, where no signal handler can run, so ``stop``
    (Ctrl-C) during that wait returns at once; nothing of the daemon's runs yet then."""
    stop = stop or threading.Event()
    bus = _open_until(connect, stop)
    if bus is None:
        return
    with bus:
        HostDaemon(bus, name=name, connect=connect, capacity=capacity, secret=secret, log=log,
                   identity=identity).serve(stop, on_ready)


def _open_until(connect, stop: threading.Event):
    """A client transport on ``connect``, or None if ``stop`` is set first (the opening
    thread is then left to Zenoh; it holds nothing of ours)."""
    box: dict = {}
    done = threading.Event()

    def open_():
        try:
            box["bus"] = ZenohTransport.open("client", connect=connect)
        except BaseException as exc:  # noqa: BLE001 - re-raised on the caller's thread
            box["error"] = exc
        done.set()
    threading.Thread(target=open_, name="zenform-host-open", daemon=True).start()
    while not done.wait(0.1):
        if stop.is_set():
            return None
    if "error" in box:
        raise box["error"]
    return box["bus"]
