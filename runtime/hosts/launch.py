"""``zenform run SCENARIO --connect ENDPOINT --hosts a,b``: the followers run on host daemons,
the coordinator and the run directory stay here.

``run_hosted`` probes the daemons, places the followers (``placement.place``), takes a
lease token per host and sends each daemon its ``Assign``. It then runs the coordinator on
this process's session, as for a local run. A daemon that goes, or an agent that a daemon
reports gone, fails the run at once (``HostLost``). ``launch`` is the one entry point of a
distributed run, on host daemons or on this machine (``run_distributed``). docs/multi-host.md.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable

from zenform.runtime.engine.factory import agent_factory_for, broadcast_length
from zenform.runtime.errors import AgentLost, TransportError
from zenform.runtime.hosts import identity as host_identity
from zenform.runtime.hosts.placement import place as place_followers
from zenform.runtime.hosts.plane import (
    ALL_ALIVE,
    Accepted,
    Assign,
    Exited,
    HostCodec,
    HostKeys,
    HostLost,
    HostRefused,
    HostRejected,
    HostsMissing,
    Info,
    Kill,
    Killed,
    Probe,
    Refused,
    host_key,
    host_of_alive,
    run_secret,
)
from zenform.runtime.launch.launcher import LOCAL_CLOCK, QUIET, check_launch, run_distributed
from zenform.runtime.launch.options import NEW_RUN, NO_RUN_DIR, THIS_MACHINE, Credentials, OptionError, Output, Topology
from zenform.runtime.launch.outcome import DistributedRun, RunFrame
from zenform.runtime.lockstep.coordinator import Coordinator
from zenform.runtime.lockstep.options import ClockOptions, CoordinatorHooks, Progress
from zenform.runtime.results.code_hash import code_hashes
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire.keys import Keys

KILL_TIMEOUT = 10.0       # a crash fault's SIGKILL, done by the daemon
LOSS_GRACE = 2.0          # after an agent loss: how long to look for its daemon's token going
PROBE_EVERY = 0.5


class HostPlane:
    """The launcher's side of the host plane: one reader thread for every daemon's outbox
    and the daemons' liveliness; waits on what it collected."""

    def __init__(self, bus, hosts: list[str], key: bytes):
        self.bus, self.hosts = bus, list(hosts)
        self.keys = {h: HostKeys(h) for h in hosts}
        self.codecs = {h: HostCodec(key, h) for h in hosts}
        self.subs = {h: bus.subscriber(self.keys[h].outbox) for h in hosts}
        self.pubs = {h: bus.publisher(self.keys[h].inbox) for h in hosts}
        self.presence = bus.presence(ALL_ALIVE)
        self.present: set[str] = set()
        self.gone: set[str] = set()
        self.inbox: list[tuple[str, object]] = []
        self.on_exit: Callable[[str, Exited], None] | None = None
        self.on_gone: Callable[[str], None] | None = None
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="zenform-host-plane", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        for s in self.subs.values():
            s.undeclare()
        self.presence.undeclare()

    def send(self, host: str, msg) -> None:
        self.pubs[host].put(self.codecs[host].encode(msg))

    # --- the reader thread --------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            busy = self._read_presence()
            for h, sub in self.subs.items():
                payload = sub.try_recv()
                if payload is not None:
                    busy = True
                    self._offer(h, payload)
            if not busy:
                self._stop.wait(0.01)

    def _read_presence(self) -> bool:
        event = self.presence.try_recv()
        if event is None:
            return False
        key, alive = event
        h = host_of_alive(key)
        if h in self.keys:
            with self._cond:
                (self.present.add if alive else self.present.discard)(h)
                if not alive:
                    self.gone.add(h)
                self._cond.notify_all()
            if not alive and self.on_gone is not None:
                self.on_gone(h)
        return True

    def _offer(self, h: str, payload: bytes) -> None:
        try:
            msg = self.codecs[h].decode(payload)
        except HostRejected as exc:
            self.codecs[h].reject(exc.kind)
            return
        if isinstance(msg, Exited) and self.on_exit is not None:
            self.on_exit(h, msg)
            return
        with self._cond:
            self.inbox.append((h, msg))
            self._cond.notify_all()

    def take(self, match: Callable[[str, object], bool], deadline: float, resend: Callable | None = None):
        """The first collected message that ``match``es (removed), or None at ``deadline``;
        ``resend()`` is called every ``PROBE_EVERY`` s while waiting."""
        next_send = 0.0
        with self._cond:
            while True:
                for k, (h, msg) in enumerate(self.inbox):
                    if match(h, msg):
                        del self.inbox[k]
                        return h, msg
                now = time.monotonic()
                if now >= deadline:
                    return None
                if resend is not None and now >= next_send:
                    next_send = now + PROBE_EVERY
                    self._cond.release()
                    try:
                        resend()
                    finally:
                        self._cond.acquire()
                    continue
                self._cond.wait(min(deadline - now, PROBE_EVERY, 0.05))

    # --- the steps ----------------------------------------------------------------------

    def probe(self, timeout: float, endpoint=None) -> dict[str, Info]:
        """Every host's ``Info`` (bounded); ``HostsMissing`` names the silent ones."""
        nonce = os.urandom(16)
        infos: dict[str, Info] = {}
        deadline = time.monotonic() + timeout

        def resend():
            for h in self.hosts:
                if h not in infos and h in self.present:
                    self.send(h, Probe(h, nonce))

        while len(infos) < len(self.hosts):
            got = self.take(lambda h, m: isinstance(m, Info) and m.nonce == nonce and h not in infos,
                            deadline, resend)
            if got is None:
                raise HostsMissing([h for h in self.hosts if h not in infos], timeout, endpoint)
            infos[got[0]] = got[1]
        return infos

    def assign(self, run_id: str, placement: dict[str, list[int]], timeout: float, **fields) -> dict[int, tuple]:
        """``Assign`` to every host with followers; ``{follower: (host, pid)}`` once all accept."""
        for h, indices in placement.items():
            self.send(h, Assign(h, run_id, indices=indices, **fields))
        pids: dict[int, tuple] = {}
        waiting = set(placement)
        deadline = time.monotonic() + timeout
        while waiting:
            got = self.take(lambda h, m: isinstance(m, (Accepted, Refused)) and m.run_id == run_id, deadline)
            if got is None:
                raise HostsMissing(sorted(waiting), timeout, what="did not start the run's agents")
            h, msg = got
            if isinstance(msg, Refused):
                raise HostRefused(h, f"refused the run: {msg.reason}")
            waiting.discard(h)
            pids.update({int(i): (h, int(pid)) for i, pid in msg.pids.items()})
        return pids

    def kill(self, host: str, run_id: str, index: int, tick: int) -> dict:
        """A crash fault: follower ``index`` SIGKILLed by its daemon (bounded)."""
        self.send(host, Kill(host, run_id, index, tick))
        got = self.take(lambda h, m: isinstance(m, Killed) and m.run_id == run_id and m.index == index,
                        time.monotonic() + KILL_TIMEOUT)
        if got is None:
            raise HostLost(host, [index], tick, f"no answer to the SIGKILL of follower {index} "
                                                f"within {KILL_TIMEOUT:.0f} s")
        return dict(got[1].info)

    def wait_gone(self, hosts, grace: float) -> str | None:
        """The first of ``hosts`` whose daemon is gone (waiting up to ``grace``), or None."""
        deadline = time.monotonic() + grace
        with self._cond:
            while True:
                for h in hosts:
                    if h in self.gone:
                        return h
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(min(left, 0.05))


def check_hosts(infos: dict[str, Info], mine: host_identity.Identity) -> dict[str, int]:
    """Each host's free room; ``HostRefused`` for another version or agent code."""
    for h, info in infos.items():
        why = host_identity.mismatch(mine, host_identity.Identity(info.version, info.code_hash),
                                     me="this machine", them=f"host {h}")
        if why is not None:
            raise HostRefused(h, why)
    return {h: max(0, info.capacity - info.busy) for h, info in infos.items()}


def _processes(pids: dict[int, tuple], per: int) -> list[dict]:
    """The manifest's entries for the hosted agents (scale mode: one per process)."""
    by_pid: dict[tuple, list[int]] = {}
    for i in sorted(pids):
        by_pid.setdefault(pids[i], []).append(i)
    out = []
    for (h, pid), indices in sorted(by_pid.items(), key=lambda kv: kv[1][0]):
        if per == 1:
            out.append({"role": "agent", "index": indices[0], "pid": pid, "host": h, "remote": True})
        else:
            out.append({"role": "agents", "indices": indices, "pid": pid, "host": h, "remote": True})
    return out


def launch(scenario, *, agent_factory: Callable | str | None = None, topology: Topology = THIS_MACHINE,
           clock: ClockOptions = LOCAL_CLOCK, progress: Progress = QUIET, output: Output = NO_RUN_DIR,
           credentials: Credentials = NEW_RUN,
           on_start: Callable[[dict], None] | None = None) -> DistributedRun:
    """A distributed run of ``scenario``: its followers on the host daemons ``topology.hosts``
    names (``run_hosted``; they run the scenario's own law), else on this machine
    (``run_distributed``, as for its options)."""
    if topology.hosts is None:
        return run_distributed(scenario, agent_factory=agent_factory, topology=topology, clock=clock,
                               progress=progress, output=output, credentials=credentials, on_start=on_start)
    if agent_factory is not None:
        raise OptionError("--hosts: the host daemons run the scenario's own law ([agent]), not agent_factory")
    return run_hosted(scenario, topology=topology, clock=clock, progress=progress, output=output,
                      credentials=credentials, on_start=on_start)


def run_hosted(scenario, *, topology: Topology, clock: ClockOptions = LOCAL_CLOCK, progress: Progress = QUIET,
               output: Output = NO_RUN_DIR, credentials: Credentials = NEW_RUN,
               identity: host_identity.Identity | None = None,
               on_start: Callable[[dict], None] | None = None) -> DistributedRun:
    """Run ``scenario`` with its followers on the daemons ``topology.hosts`` (see the module
    docstring), through the router ``topology.connect`` the daemons joined.

    ``credentials``: the run id (None: a new one) and the host key the daemons were started
    with (``--secret-file``; None: the insecure public one), from which both sides derive the
    run's secret. ``identity``: the version and code hash this side states (default: the
    installed ones). Raises ``HostsMissing``, ``HostRefused``, ``HostLost`` (``TransportError``
    subclasses), ``ScenarioError`` for a placement that does not fit, ``OptionError`` before
    anything starts; ``KeyboardInterrupt`` / ``RunAborted`` as a local run. The run directory
    (``output``) is written as for ``run_distributed``; ``on_start(info)`` once every daemon
    has started its agents."""
    per = check_launch(scenario, topology, output)
    if topology.hosts is None:
        raise OptionError("--hosts: give the host daemons that run the followers")
    credentials = credentials.named()
    run_id, hosts = credentials.id, list(topology.hosts.names)
    endpoint = topology.connect[0]
    processes = [{"role": "coordinator", "pid": os.getpid(), "host": socket.gethostname()}]
    frame = RunFrame(scenario, output, run_id=run_id, router_endpoint=endpoint, transport_mode="client",
                     sync=clock.sync, hosts=hosts, processes=processes)

    def started(procs: list[dict]) -> None:
        if on_start is not None:
            on_start({"run_id": run_id, "prefix": Keys(run_id).prefix, "endpoint": endpoint,
                      "processes": [dict(p) for p in procs]})

    with frame, transport.open_client(list(topology.connect)) as session:
        plane = HostPlane(transport.ZenohTransport(session), hosts, host_key(credentials.secret))
        try:
            progress.say(f"waiting for hosts {', '.join(hosts)}")
            me = identity or host_identity.identity()
            free = check_hosts(plane.probe(topology.hosts.timeout, list(topology.connect)), me)
            placement = {h: ix for h, ix in place_followers(int(scenario.n_followers), hosts, free,
                                                            topology.hosts.place).items() if ix}
            hosted = _Hosted(plane, scenario, credentials, placement, per)
            report = hosted.run(frame, session, clock, progress, me, processes, started)
        finally:
            plane.close()
    return frame.finish(frame.run(report, endpoint=endpoint, processes=processes), processes)


class _Hosted:
    """One run's followers on their daemons: leases, the coordinator, the ``Assign``s
    (``credentials``: the run id and the host key)."""

    def __init__(self, plane: HostPlane, scenario, credentials: Credentials, placement: dict[str, list[int]],
                 per: int):
        self.plane, self.scenario, self.placement, self.per = plane, scenario, placement, per
        self.run_id, self.key = credentials.id, host_key(credentials.secret)
        self.holder = {i: h for h, ix in placement.items() for i in ix}

    def run(self, frame: RunFrame, session, clock: ClockOptions, progress: Progress,
            me: host_identity.Identity, processes: list[dict], started: Callable[[list[dict]], None]):
        """Lease every host, start the coordinator, assign the followers and drive the run;
        the coordinator's report."""
        plane, run_id, placement, key = self.plane, self.run_id, self.placement, self.key
        nonce = os.urandom(16)
        leases = [plane.bus.token(HostKeys(h).lease(run_id)) for h in placement]
        try:
            frame.coord = coord = Coordinator(
                session, self.scenario, run_id=run_id, secret=run_secret(key, run_id, nonce), clock=clock,
                progress=progress,
                hooks=CoordinatorHooks(on_crash=lambda a, k: plane.kill(self.holder[a], run_id, a, k)),
                broadcast_length=broadcast_length(agent_factory_for(None, self.scenario), self.scenario))
            _watch(plane, coord, placement)
            progress.say(f"assigning {len(self.holder)} followers to {len(placement)} hosts")
            pids = plane.assign(run_id, placement, clock.timeouts.startup, nonce=nonce, version=me.version,
                                code_hash=me.code_hash, code=code_hashes(self.scenario).as_dict(),
                                scenario=self.scenario.resolved,
                                options={"agents_per_process": self.per, "wait_timeout": clock.timeouts.wait,
                                         "startup_timeout": clock.timeouts.startup, "sync": clock.sync})
            processes.extend(_processes(pids, self.per))
            if frame.rundir is not None:
                frame.rundir.write_manifest(processes=processes, placement=placement)
            started(processes)
            return _drive(coord, plane, placement)
        finally:
            for t in leases:
                t.undeclare()


def _watch(plane: HostPlane, coord: Coordinator, placement: dict[str, list[int]]) -> None:
    """A daemon gone or an agent process it reports gone fails the run at once (before tick
    0 too: the coordinator would otherwise wait out its start-up)."""
    def live() -> bool:
        return coord.running or coord.tick is None

    def on_gone(h: str) -> None:
        if h in placement and live():
            coord.fail(HostLost(h, placement[h], coord.tick))

    def on_exit(h: str, msg: Exited) -> None:
        if msg.index in placement.get(h, []) and msg.index not in coord.dead and live():
            coord.fail(AgentLost(msg.index, coord.tick, f"on host {h}: {msg.detail}"))

    plane.on_gone, plane.on_exit = on_gone, on_exit


def _drive(coord: Coordinator, plane: HostPlane, placement: dict[str, list[int]]):
    """``coord.run()``; an agent loss whose daemon went too becomes that host's loss."""
    try:
        return coord.run()
    except HostLost:
        raise
    except TransportError as exc:
        agent = getattr(exc, "agent", None)
        suspects = [h for h, ix in placement.items() if agent in ix] if isinstance(agent, int) else list(placement)
        h = plane.wait_gone(suspects, LOSS_GRACE)
        if h is None:
            raise
        raise HostLost(h, placement[h], getattr(exc, "tick", coord.tick)) from exc
