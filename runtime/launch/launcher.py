"""Start a whole distributed run on this machine: router, coordinator and one process per agent.

Two topologies. ``peer``: the launcher's coordinator session and every agent
listen on their own free loopback port; each agent connects to the coordinator and to the
agents it exchanges states with, so grants, states and acknowledgements all take one hop.
``client`` (the default; as fast at N = 4 and faster at N = 16 on a 2-core machine, where
the mesh's extra sockets and threads cost more CPU than the saved hop): the launcher process hosts the Zenoh router (a session in router mode listening
on ``tcp/127.0.0.1:<free port>``) and the coordinator, which uses that router session
directly; states take two hops (agent -> router -> agent). With ``connect`` it instead joins
an existing router as a client. Every follower runs in its own process, forked from the
agents' fork server (``agent_server``: a fresh interpreter that imported numpy, numba and the
kernel and never Zenoh; else ``multiprocessing`` "spawn"), never a fork of a process holding
a Zenoh session; it opens its own client sessions.

Planes (``bus.Planes``): every participant has one session per traffic plane, the control
plane (States) and the clock plane (everything else). Client mode hosts two routers here,
one per plane (``manifest.plane_endpoints``); peer mode gives every agent one listening
endpoint per plane (a clock endpoint only under neighbour sync, whose tick notes go agent to
agent). The kernel's byte counts are taken per plane on those ports (``traffic.json``'s
``planes``).

Authenticity: the launcher makes a per-run secret (``secrets.token_bytes(32)``) and hands it
to each agent inside the spawn ``spec`` dict, which ``multiprocessing`` pickles through the
pipe it opens to the new interpreter: never on a command line, in the environment or on disk.
Every message is sealed with it (``runtime/wire/codec.py``). Before spawning, the launcher steps a
throwaway agent once so that the numba kernel is compiled into the on-disk cache by one
process, and the N agents load it instead of compiling it in parallel.

Every started process is recorded (role and pid) for the manifest. Ctrl-C, SIGTERM and any
failure terminate every child within 5 s: SIGTERM first, SIGKILL for stragglers; the agents
also ask the kernel for SIGTERM when the launcher dies (``PR_SET_PDEATHSIG``) and exit by
themselves when the coordinator's liveliness token goes.
"""

from __future__ import annotations

import os
import secrets
import socket
import time
import warnings
from collections.abc import Callable

from zenform.runtime.wire import codec, protocol
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.transport.bus import CLOCK, CONTROL
from zenform.runtime.launch.children import AgentProcesses, prestart
from zenform.runtime.lockstep.options import ClockOptions, CoordinatorHooks, Pacing, Progress, Timeouts
from zenform.runtime.lockstep.coordinator import Coordinator
from zenform.runtime.engine.factory import agent_factory_for, broadcast_length, warm_kernel_cache
from zenform.runtime.wire.keys import Keys, check_run_id
from zenform.runtime.launch.live import LiveRecording
from zenform.runtime.launch.outcome import DistributedRun, RunFrame
from zenform.runtime.wire.protocol import check_sync


def check_agents_per_process(scenario, k: int | None) -> int:
    """``agents_per_process`` as an int >= 1 (None: 1, one process per follower); a
    ``ValueError`` for K > 1 with crash faults, whose SIGKILL would take K agents down."""
    per = 1 if k is None else int(k)
    if per < 1 or (k is not None and per != k):
        raise ValueError(f"agents_per_process {k!r}: give a whole number >= 1")
    if per > 1 and not getattr(scenario, "plain", True):
        from zenform.runtime.network import faults
        if faults.crash_ticks(scenario):
            raise ValueError(f"[faults] crash needs one process per agent (a crash is a SIGKILL of "
                             f"the agent's process, which would take all {per} agents it hosts): "
                             f"drop --agents-per-process or the crash faults")
    return per


def new_run_id() -> str:
    return time.strftime("r%Y%m%dT%H%M%S") + "-" + secrets.token_hex(3)


class _Topology:
    """Every session of this process and where every agent listens and connects, per
    traffic plane (``bus.Planes``): a peer mesh on loopback, two routers hosted here (one
    per plane), or (``connect``) an existing router that both planes' sessions join. The
    coordinator's session is its clock-plane session (``session``); used as a ``with`` block."""

    def __init__(self, scenario, mode: str, connect, sync: str = protocol.COORDINATOR):
        n = int(scenario.n_followers)
        self.processes: list[dict] = []
        self.agent_listen: list = [None] * n
        self.extra: list = []        # sessions besides ``session`` (the control router)
        if mode == "peer":
            self._mesh(scenario, n, sync)
        elif connect is None:
            self._routers(n)
        else:
            endpoints = [connect] if isinstance(connect, str) else list(connect)
            self.endpoint, self.endpoints, self.kernel_ports = endpoints[0], None, {}
            self.session = transport.open_client(connect)
            self.agent_connect = [endpoints] * n
        self.processes.append({"role": "coordinator", "pid": os.getpid(),
                               **({"endpoint": self.endpoint} if mode == "peer" else {})})

    def _mesh(self, scenario, n: int, sync: str) -> None:
        """Peer mode: the clock plane links every agent to the coordinator (and, under
        neighbour sync, to its neighbours, for the tick notes); the control plane links
        every agent to the agents it exchanges States with."""
        self.session, self.endpoint = transport.open_listening("peer")
        self.endpoints = {CLOCK: self.endpoint}
        notes = sync == protocol.NEIGHBOURS
        control = [transport.loopback_endpoint() for _ in range(n)]
        clock = [transport.loopback_endpoint() if notes else None for _ in range(n)]
        linked = _linked(scenario)
        lower = [sorted(j for j in linked[i] if j < i) for i in range(n)]
        self.agent_listen = [{CONTROL: control[i], CLOCK: clock[i]} for i in range(n)]
        self.agent_connect = [{CONTROL: [control[j] for j in lower[i]],
                               CLOCK: [self.endpoint] + ([clock[j] for j in lower[i]] if notes else [])}
                              for i in range(n)]
        self.kernel_ports = {CONTROL: [transport.port_of(e) for e in control],
                             CLOCK: [transport.port_of(e) for e in [self.endpoint] + clock if e]}

    def _routers(self, n: int) -> None:
        """Client mode: a router per plane, both hosted here; the clock router is the
        coordinator's session."""
        self.session, self.endpoint = transport.open_listening("router")
        try:
            control, control_endpoint = transport.open_listening("router")
        except BaseException:
            self.session.close()
            raise
        self.extra.append(control)
        self.endpoints = {CONTROL: control_endpoint, CLOCK: self.endpoint}
        self.processes.append({"role": "router", "pid": os.getpid(), "endpoint": self.endpoint,
                               "endpoints": dict(self.endpoints)})
        self.kernel_ports = {p: [transport.port_of(e)] for p, e in self.endpoints.items()}
        self.agent_connect = [{p: [e] for p, e in self.endpoints.items()}] * n

    def __enter__(self) -> _Topology:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        """Close every session. A close that fails (behind a flooded router Zenoh's
        ``ZError: close operation timed out``, docs/multi-host.md) never replaces the run's
        outcome: the run's own error stays the one raised (the close's failure added to it
        as a note), and a run that completed keeps its results (the failure as a
        ``RuntimeWarning``)."""
        for s in [*self.extra, self.session]:
            try:
                s.close()
            except Exception as failed:  # noqa: BLE001 - any close failure, reported below
                text = f"closing a Zenoh session failed: {type(failed).__name__}: {failed}"
                if exc is not None:
                    exc.add_note(text)
                else:
                    warnings.warn(text, RuntimeWarning, stacklevel=2)


class _KernelBytes:
    """The kernel's byte counts on the hosted ports, per plane: after the last tick, and at
    the end (``total_with_results``)."""

    def __init__(self, ports: dict):
        self.ports, self.after = ports, None

    def after_ticks(self) -> None:
        if self.ports:
            self.after = transport.tcp_bytes_by_plane(self.ports)

    def before_stop(self) -> dict | None:
        if not self.ports or self.after is None:
            return None
        end = transport.tcp_bytes_by_plane(self.ports)
        if end is None:
            return None
        planes = {p: {**v, "total_with_results": end["planes"][p]["total"]}
                  for p, v in self.after["planes"].items()}
        return {**self.after, "total_with_results": end["total"], "planes": planes}


def _check_options(scenario, mode: str, connect, agents_per_process, sync: str) -> int:
    """The launch options' errors (ValueError) before anything starts; the agents per process."""
    if mode not in ("peer", "client"):
        raise ValueError(f"mode {mode!r} is neither 'peer' nor 'client'")
    per = check_agents_per_process(scenario, agents_per_process)
    check_sync(scenario, sync)
    if mode == "peer" and connect is not None:
        raise ValueError("peer mode starts its own mesh on loopback; an existing router (--connect) "
                         "needs --mode client")
    return per


def run_distributed(scenario, *, agent_factory: Callable | str | None = None, out_dir=None,
                    connect: str | list[str] | None = None, run_id: str | None = None,
                    progress: Callable[[dict], None] | None = None, progress_interval: float = 0.5,
                    startup_timeout: float = protocol.LOCAL_STARTUP_TIMEOUT,
                    wait_timeout: float = protocol.WAIT_TIMEOUT,
                    on_start: Callable[[dict], None] | None = None, figures: bool = True,
                    overwrite: bool = False, mode: str = "client", tol: float | None = None,
                    secret: bytes | None = None, warm: bool = True,
                    recording: dict | None = None, agents_per_process: int | None = None,
                    sync: str = protocol.COORDINATOR,
                    status: Callable[[str], None] | None = None, pace: float | None = None,
                    pace_tolerance: float | None = None) -> DistributedRun:
    """Run ``scenario`` with one OS process per follower, in lock-step over Zenoh.

    ``agents_per_process`` K (scale mode, K > 1): each process hosts K followers (the last
    one fewer), every one still its own Zenoh participant (own session, liveliness tokens,
    subscriptions and publishers, one thread each: ``spawn.run_nodes``), so
    messages, traffic counts and results are those of one process per follower; the
    manifest lists each such process as ``{"role": "agents", "indices": [...], "pid": ...}``.
    Crash faults (a SIGKILL of the agent's process) are refused in scale mode (ValueError).

    ``sync``: ``"coordinator"`` (this function's default: every tick starts on the
    coordinator's grant) or ``"neighbours"`` (the CLI's default, ``protocol.DEFAULT_SYNC``:
    after the coordinator's first grant every agent starts tick k once its neighbours' tick
    notes of tick k-1, and the states they announce, are in; one hop per tick instead of
    two). Every fault schedule runs under both (``protocol.check_sync``); results are
    bit-identical either way.

    ``agent_factory(scenario, index)`` builds a follower (a picklable callable or
    ``"module:attr"``). ``connect``: an existing router's endpoint; otherwise this process
    becomes the router on a free loopback port. ``on_start(info)`` is called once every
    process is started (``info``: run_id, prefix, endpoint, processes), e.g. to write the
    manifest with ``complete: false``. ``progress(d)`` gets, about every
    ``progress_interval`` s: tick, n_ticks, sim_time, ticks_per_s, state_messages,
    state_bytes, sync_messages. ``out_dir``: if given, the run directory is written there
    (``zenform.runtime.results.rundir.RunDir``, engine "distributed"): the manifest with
    ``complete: false``, run id, key prefix, router endpoint and every process as soon as
    they are started, the results and ``traffic.json`` at the end (``figures`` and
    ``overwrite`` go to it); a failed run leaves the manifest incomplete with the error.
    ``mode``: ``"client"`` (the default: a star through the router this process hosts; the
    fastest at N = 16 and as fast at N = 4 on the 2-core machine, bench/results/runtime.json)
    or ``"peer"`` (without ``connect``: this process and every agent listen on their own
    free loopback ports, one per plane; each agent connects to the coordinator (clock plane)
    and to the lower-numbered agents it exchanges states with (control plane; under neighbour
    sync the clock plane too, for the tick notes), so states take one hop). Every process
    opens one session per traffic plane (``bus.Planes``; two routers here in client mode).
    Raises ``TransportError`` subclasses naming agent and tick; ``KeyboardInterrupt`` /
    ``RunAborted`` on Ctrl-C / SIGTERM. No child outlives it. ``secret``: the run's key
    (default: a fresh ``secrets.token_bytes(32)``), passed to the agents through the spawn
    pipe. ``warm``: compile the agent's kernel into the on-disk cache here first.
    A run that fails after tick 0 keeps what the agents had recorded: ``partial.npz`` in the
    run directory (``manifest.partial`` says which agents and up to which tick).
    ``recording``: stream the run into one rerun recording (application "zenform", recording
    id = the run id), every agent logging its own part: ``{"rrd": FILE}`` (each process writes
    a part, merged into FILE at the end), ``{"spawn": True}`` (a viewer started here) or
    ``{"connect": URL}``; optional ``"stride"``, ``"trail"``. Non-strict: it never changes or
    stops the run. None: rerun is not imported.
    ``pace``: simulated seconds per wall-clock second (None: unpaced; ``runtime/lockstep/pacing.py``),
    the late ticks in ``traffic["pacing"]``; ``pace_tolerance``: seconds past a tick's
    deadline still on time (default ``pacing.TOLERANCE_S``).
    ``status(text)``: told each start-up phase ("compiling the kernel (once)", "starting P
    processes", "waiting for agents k/N", "tick 0"), e.g. for the CLI to print.
    """
    run_id = check_run_id(run_id or new_run_id())
    per = _check_options(scenario, mode, connect, agents_per_process, sync)
    prestart()          # the agents' fork server imports while this process goes on
    keys = Keys(run_id)
    frame = RunFrame(scenario, out_dir, overwrite=overwrite, run_id=run_id, key_prefix=keys.prefix,
                     processes=[])
    say = status or (lambda text: None)
    node = {"run_id": run_id, "mode": mode, "secret": codec.new_secret() if secret is None else secret,
            "agent_factory": agent_factory, "wait_timeout": wait_timeout,
            "startup_timeout": startup_timeout, "sync": sync}
    with frame:
        live = LiveRecording(recording, scenario, run_id) if recording else None
        if live is not None:
            frame.on_abort.append(lambda: live.close(None))
        if warm:
            warm_kernel_cache(agent_factory, scenario, status=say)
        top = _Topology(scenario, mode, connect, sync)
        with top:
            kernel = _KernelBytes(top.kernel_ports)
            agents = AgentProcesses(scenario, top, per, node, live)
            frame.coord = coord = Coordinator(
                top.session, scenario, run_id=run_id, secret=node["secret"],
                clock=ClockOptions(sync, Timeouts(startup_timeout, wait_timeout), Pacing(pace, pace_tolerance)),
                progress=Progress(progress, progress_interval, status),
                hooks=CoordinatorHooks(kernel.after_ticks, kernel.before_stop, agents.kill_crashed),
                broadcast_length=broadcast_length(agent_factory_for(agent_factory, scenario), scenario))
            ok = False
            try:
                say(f"starting {len(agents.groups)} processes")
                agents.start(coord)
                if figures and frame.rundir is not None:   # after the agents' fork server, not beside it
                    from zenform.runtime.figures.draw import prewarm
                    prewarm(busy=True)
                _announce(frame.rundir, on_start, run_id, keys, top, mode, sync)
                report = coord.run()
                ok = True
            finally:
                agents.reap(ok)
    run = frame.run(report, endpoint=top.endpoint, processes=top.processes)
    if live is not None:
        run.recording = live.close(run.sim_result(scenario))
    return frame.finish(run, top.processes, figures, tol)


def _announce(rundir, on_start, run_id: str, keys: Keys, top: _Topology, mode: str, sync: str) -> None:
    """Every process is started: the manifest (still incomplete) and ``on_start``."""
    if rundir is not None:
        rundir.write_manifest(router_endpoint=top.endpoint, plane_endpoints=top.endpoints,
                              transport_mode=mode, sync=sync, processes=top.processes)
    if on_start is not None:
        on_start({"run_id": run_id, "prefix": keys.prefix, "endpoint": top.endpoint,
                  "endpoints": None if top.endpoints is None else dict(top.endpoints),
                  "processes": [dict(p) for p in top.processes]})


def _linked(scenario) -> list[set[int]]:
    """For each follower, the followers it hears or that hear it."""
    from zenform.agents.graphs import linked

    return [set(linked(scenario.adjacency, i)) for i in range(scenario.n_followers)]


def coordinate(scenario, *, run_id: str, connect=None, listen=None, out_dir=None,
               progress: Callable[[dict], None] | None = None,
               startup_timeout: float = protocol.MULTIHOST_STARTUP_TIMEOUT,
               wait_timeout: float = protocol.WAIT_TIMEOUT, figures: bool = True, overwrite: bool = False,
               tol: float | None = None, on_start: Callable[[dict], None] | None = None,
               secret: bytes | None = None, sync: str = "coordinator", pace: float | None = None,
               pace_tolerance: float | None = None, agent_factory=None) -> DistributedRun:
    """The coordinator of a multi-host run (``zenform coordinator``), into a run directory.

    The agents are started elsewhere (``zenform agent --id I --run-id RUN_ID``); this waits
    (``startup_timeout``) for all of them, drives the ticks and writes the run directory.
    ``connect``: the router's endpoint(s); or ``listen``: be the router. Kernel byte counts
    are ``null`` (the router's sockets are not this process's). ``secret``: the run's key,
    shared with the agents out of band (``--secret-file`` / ``$ZENFORM_SECRET``); None uses
    the insecure key derived from the run id (tags then reject garbage, not spoofing).
    ``sync``: as in ``run_distributed``; every agent must be started with the same.
    ``pace``, ``pace_tolerance``: as in ``run_distributed`` (the agents learn the pace from
    the coordinator's first grant). ``agent_factory``: the agents' law, for the state byte
    counts (None: the scenario's).
    """
    from zenform.runtime.launch.standalone import run_coordinator

    run_id = check_run_id(run_id)
    check_sync(scenario, sync)
    keys = Keys(run_id)
    endpoint = (connect if isinstance(connect, str) else (connect or [None])[0]) or \
        (listen if isinstance(listen, str) else (listen or [None])[0])
    processes = [{"role": "coordinator", "pid": os.getpid(), "host": socket.gethostname()}]
    if not connect:
        processes.insert(0, {"role": "router", "pid": os.getpid(), "endpoint": endpoint})
    frame = RunFrame(scenario, out_dir, overwrite=overwrite, run_id=run_id, key_prefix=keys.prefix,
                     sigterm=False, router_endpoint=endpoint, transport_mode="client", sync=sync,
                     processes=processes)
    if on_start is not None:
        on_start({"run_id": run_id, "prefix": keys.prefix, "endpoint": endpoint, "processes": processes})
    with frame:
        report = run_coordinator(scenario, run_id=run_id, connect=connect, listen=listen,
                                 created=lambda coord: setattr(frame, "coord", coord), secret=secret,
                                 clock=ClockOptions(sync, Timeouts(startup_timeout, wait_timeout),
                                                    Pacing(pace, pace_tolerance)),
                                 progress=Progress(progress),
                                 broadcast_length=broadcast_length(agent_factory_for(agent_factory, scenario), scenario))
    # the agents ran elsewhere: their pids come back in their counters
    for i in sorted(report.results):
        processes.append({"role": "agent", "index": i, "pid": report.results[i].counters.get("pid"),
                          "remote": True})
    return frame.finish(frame.run(report, endpoint=endpoint, processes=processes), processes, figures, tol)
