"""``zenform run SCENARIO --connect ENDPOINT --hosts a,b``: the followers on host daemons,
the coordinator and the run directory here.

1. ``HostPlane.probe``: wait (bounded, ``host_timeout``) for each daemon's liveliness token
   and its ``Info`` (answer to a ``Probe``); a host that is not there is named
   (``HostsMissing``); a daemon with another zenform version or agent code is refused
   (``HostRefused``), as the daemon refuses such a launcher.
2. ``placement.place``: the followers over the hosts (round robin or ``[deploy] place``)
   within each daemon's free capacity (``ScenarioError`` otherwise).
3. A lease token per host (``zenform/_hosts/<name>/lease/<run_id>``), then one ``Assign``
   each: the resolved scenario (``Scenario.resolved``), the followers, the run's options and
   a nonce from which both sides derive the run secret (``host_wire.run_secret``). Every
   daemon answers ``Accepted`` (pids) or ``Refused`` (bounded: ``startup_timeout``).
4. The coordinator on this process's session (``coordinator.Coordinator``), exactly as for a
   local run. A daemon's token going mid-run, or an agent process it reports gone, fails the
   run at once; an agent loss is reported as the loss of its host when that host's daemon is
   gone too (``HostLost``: the host and the followers it held). Crash faults are SIGKILLs
   the daemon performs (``Kill``).
5. The leases go (the daemons reap what is left); the run directory is written here.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable

from zenform.runtime.hosts import identity as host_identity
from zenform.runtime.wire import protocol
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.lockstep.options import ClockOptions, CoordinatorHooks, Pacing, Progress, Timeouts
from zenform.runtime.lockstep.coordinator import Coordinator
from zenform.runtime.errors import AgentLost, TransportError
from zenform.runtime.engine.factory import agent_factory_for, broadcast_length
from zenform.runtime.hosts.plane import (ALL_ALIVE, Accepted, Assign, Exited, HostCodec, HostKeys, HostLost,
                                       HostRefused, HostRejected, HostsMissing, Info, Kill, Killed, Probe,
                                       Refused, host_key, host_of_alive, run_secret)
from zenform.runtime.wire.keys import Keys, check_run_id
from zenform.runtime.launch.outcome import DistributedRun, RunFrame

HOST_TIMEOUT = 30.0       # how long to wait for the hosts to be present and answer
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


def run_hosted(scenario, *, hosts: list[str], connect, place: dict | None = None, out_dir=None,
               run_id: str | None = None, secret: bytes | None = None,
               progress: Callable[[dict], None] | None = None, figures: bool = True, overwrite: bool = False,
               tol: float | None = None, wait_timeout: float = protocol.WAIT_TIMEOUT,
               startup_timeout: float = protocol.LOCAL_STARTUP_TIMEOUT, host_timeout: float = HOST_TIMEOUT,
               agents_per_process: int | None = None, sync: str = protocol.COORDINATOR,
               status: Callable[[str], None] | None = None,
               identity: host_identity.Identity | None = None, pace: float | None = None,
               pace_tolerance: float | None = None) -> DistributedRun:
    """Run ``scenario`` with its followers on the daemons ``hosts`` (see the module docstring).

    ``connect``: the router's endpoint(s), shared with the daemons. ``secret``: the host key
    the daemons were started with (``--secret-file``), None for the insecure public one.
    ``place``: ``{host: [followers]}`` (default round robin). Raises ``HostsMissing``,
    ``HostRefused``, ``HostLost`` (``TransportError`` subclasses), ``ScenarioError`` for a
    placement that does not fit; ``KeyboardInterrupt`` / ``RunAborted`` as a local run.
    ``identity``: the version and code hash this side states (default: the installed ones). The
    run directory (``out_dir``) is written as for ``run_distributed``, a failed run's with
    the error and the survivors' records (``partial.npz``). ``pace``, ``pace_tolerance``: as
    in ``run_distributed``; the daemons' agents learn the pace from the first grant."""
    from zenform.runtime.launch.launcher import check_agents_per_process, new_run_id
    from zenform.runtime.hosts.placement import place as place_followers

    run_id = check_run_id(run_id or new_run_id())
    per = check_agents_per_process(scenario, agents_per_process)
    protocol.check_sync(scenario, sync)
    keys, key = Keys(run_id), host_key(secret)
    say = status or (lambda text: None)
    endpoint = connect if isinstance(connect, str) else list(connect)[0]
    processes = [{"role": "coordinator", "pid": os.getpid(), "host": socket.gethostname()}]
    frame = RunFrame(scenario, out_dir, overwrite=overwrite, run_id=run_id, key_prefix=keys.prefix,
                     router_endpoint=endpoint, transport_mode="client", sync=sync, hosts=list(hosts),
                     processes=processes)
    rundir = frame.rundir
    with frame:
        with transport.open_client(connect) as session:
            bus = transport.ZenohTransport(session)
            plane = HostPlane(bus, hosts, key)
            try:
                say(f"waiting for hosts {', '.join(hosts)}")
                me = identity or host_identity.identity()
                free = check_hosts(plane.probe(host_timeout, connect), me)
                placement = {h: ix for h, ix in place_followers(int(scenario.n_followers), list(hosts), free,
                                                                place).items() if ix}
                holder = {i: h for h, ix in placement.items() for i in ix}
                nonce = os.urandom(16)
                leases = [bus.token(HostKeys(h).lease(run_id)) for h in placement]
                try:
                    frame.coord = coord = Coordinator(
                        session, scenario, run_id=run_id, secret=run_secret(key, run_id, nonce),
                        clock=ClockOptions(sync, Timeouts(startup_timeout, wait_timeout), Pacing(pace, pace_tolerance)),
                        progress=Progress(progress, status=status),
                        hooks=CoordinatorHooks(on_crash=lambda a, k: plane.kill(holder[a], run_id, a, k)),
                        broadcast_length=broadcast_length(agent_factory_for(None, scenario), scenario))
                    _watch(plane, coord, placement)
                    say(f"assigning {len(holder)} followers to {len(placement)} hosts")
                    pids = plane.assign(run_id, placement, startup_timeout, nonce=nonce, version=me.version,
                                        code_hash=me.code_hash, scenario=scenario.resolved,
                                        options={"agents_per_process": per, "wait_timeout": wait_timeout,
                                                 "startup_timeout": startup_timeout, "sync": sync})
                    processes.extend(_processes(pids, per))
                    if rundir is not None:
                        rundir.write_manifest(processes=processes, placement=placement)
                    report = _drive(coord, plane, placement)
                finally:
                    for t in leases:
                        t.undeclare()
            finally:
                plane.close()
    return frame.finish(frame.run(report, endpoint=endpoint, processes=processes), processes, figures, tol)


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
