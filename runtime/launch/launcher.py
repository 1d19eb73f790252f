"""Start a whole distributed run on this machine: routers, the coordinator, one process per agent.

In ``client`` mode (the default) the launcher hosts one Zenoh router per plane on free
loopback ports, and the coordinator uses the routers' sessions. With ``connect`` it joins an
existing router instead. In ``peer`` mode every process listens on its own endpoints. The
launcher makes the run's secret, warms the kernel cache once, starts the agents
(``children``) and records every process for the manifest. On Ctrl-C, SIGTERM or a failure
it stops every process. docs/runtime.md, "What zenform run starts".
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable

from zenform.agents import group_step
from zenform.agents.agent import FollowerAgent
from zenform.agents.graphs import linked
from zenform.runtime.engine.factory import agent_factory_for, broadcast_length, warm_kernel_cache
from zenform.runtime.figures.draw import prewarm
from zenform.runtime.launch.children import AgentProcesses, prestart
from zenform.runtime.launch.live import LiveRecording
from zenform.runtime.launch.options import (
    AUTO,
    AUTO_ALONE_PER_CORE,
    AUTO_PROCESSES_PER_CORE,
    NEW_RUN,
    NO_RUN_DIR,
    THIS_MACHINE,
    Credentials,
    OptionError,
    Output,
    Topology,
    agents_per_process,
    auto_per_process,
    usable_cores,
)
from zenform.runtime.launch.outcome import DistributedRun, RunFrame
from zenform.runtime.launch.spawn import Endpoints, NodeSpec
from zenform.runtime.lockstep.coordinator import Coordinator
from zenform.runtime.lockstep.options import ClockOptions, CoordinatorHooks, Progress, Timeouts
from zenform.runtime.network import faults
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.transport.bus import CLOCK, CONTROL
from zenform.runtime.wire import codec, protocol
from zenform.runtime.wire.keys import Keys

#: the clock of a run on this machine unless told otherwise: a grant every tick, and the
#: start-up time N agents take on a busy machine (``protocol.LOCAL_STARTUP_TIMEOUT``)
LOCAL_CLOCK = ClockOptions(timeouts=Timeouts(startup=protocol.LOCAL_STARTUP_TIMEOUT))
#: nobody listens (the launch functions' default ``progress``)
QUIET = Progress()


def check_agents_per_process(scenario, k: int | str | None, cores: int | None = None) -> int:
    """``agents_per_process`` as an int >= 1 (None: 1, one process per follower; ``"auto"``:
    ``options.auto_per_process`` of the followers and ``cores``, default the usable ones,
    and 1 under crash faults); an ``OptionError`` for K > 1 with crash faults, whose SIGKILL
    would take K agents down."""
    per = agents_per_process(k)
    crashes = not scenario.plain and bool(faults.crash_ticks(scenario))
    if per == AUTO:
        return 1 if crashes else auto_per_process(int(scenario.n_followers), cores or usable_cores())
    assert isinstance(per, int)
    if per > 1 and crashes:
        raise OptionError(f"--agents-per-process: [faults] crash needs one process per agent (a crash is a "
                          f"SIGKILL of the agent's process, which would take all {per} agents it hosts): "
                          f"drop --agents-per-process or the crash faults")
    return per


def check_launch(scenario, topology: Topology, output: Output) -> int:
    """What ``scenario`` and the options rule out together (``OptionError``), before anything
    starts; the agents per process."""
    if topology.hosts is not None and output.recording is not None:
        raise OptionError("--hosts: a run on host daemons does not record to rerun yet; "
                          "drop --rerun/--rerun-connect/--rrd")
    if topology.listen:
        raise OptionError("--listen: a run started here picks its own endpoints (listening is the "
                          "multi-host coordinator's)")
    per = check_agents_per_process(scenario, topology.agents_per_process)
    output.check()
    return per


class Sessions:
    """Every session of this process and where every agent listens and connects, per
    traffic plane (``bus.Planes``): a peer mesh on loopback, two routers hosted here (one
    per plane), or (``topology.connect``) an existing router that both planes' sessions
    join. The coordinator's session is its clock-plane session (``session``); used as a
    ``with`` block."""

    endpoint: str
    endpoints: dict[str, str] | None            # per plane (None: the one router ``connect`` names)
    kernel_ports: dict[str, list[int | None]]   # the hosted ports per plane (``_KernelBytes``)
    agent_connect: list[Endpoints]

    def __init__(self, scenario, topology: Topology, sync: str = protocol.COORDINATOR):
        n = int(scenario.n_followers)
        self.processes: list[dict] = []
        self.agent_listen: list = [None] * n
        self.extra: list = []        # sessions besides ``session`` (the control router)
        if topology.mode == "peer":
            self._mesh(scenario, n, sync)
        elif not topology.connect:
            self._routers(n)
        else:
            endpoints = list(topology.connect)
            self.endpoint, self.endpoints, self.kernel_ports = endpoints[0], None, {}
            self.session = transport.open_client(endpoints)
            self.agent_connect = [endpoints] * n
        self.processes.append({"role": "coordinator", "pid": os.getpid(),
                               **({"endpoint": self.endpoint} if topology.mode == "peer" else {})})

    def _mesh(self, scenario, n: int, sync: str) -> None:
        """Peer mode: the clock plane links every agent to the coordinator (and, under
        neighbour sync, to its neighbours, for the tick notes); the control plane links
        every agent to the agents it exchanges States with."""
        self.session, self.endpoint = transport.open_listening("peer")
        self.endpoints = {CLOCK: self.endpoint}
        neighbour_notes = sync == protocol.NEIGHBOURS
        own = transport.port_of(self.endpoint)
        ports = transport.loopback_endpoints(2 * n if neighbour_notes else n, taken=() if own is None else {own})
        control, clock = ports[:n], (ports[n:] if neighbour_notes else None)
        lower = [sorted(j for j in linked(scenario.adjacency, i) if j < i) for i in range(n)]
        self.agent_listen = [{CONTROL: control[i], CLOCK: None if clock is None else clock[i]} for i in range(n)]
        self.agent_connect = [{CONTROL: [control[j] for j in lower[i]],
                               CLOCK: [self.endpoint] + ([] if clock is None else [clock[j] for j in lower[i]])}
                              for i in range(n)]
        self.kernel_ports = {CONTROL: [transport.port_of(e) for e in control],
                             CLOCK: [transport.port_of(e) for e in [self.endpoint, *(clock or [])]]}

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

    def __enter__(self) -> Sessions:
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
        self.ports = ports
        self.after: dict | None = None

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


def run_distributed(scenario, *, agent_factory: Callable | str | None = None, topology: Topology = THIS_MACHINE,
                    clock: ClockOptions = LOCAL_CLOCK, progress: Progress = QUIET, output: Output = NO_RUN_DIR,
                    credentials: Credentials = NEW_RUN,
                    on_start: Callable[[dict], None] | None = None) -> DistributedRun:
    """Run ``scenario`` on this machine with one OS process per follower (``topology``'s K in
    scale mode), in lock-step over Zenoh; the result is bit-identical to the reference engine's.

    ``agent_factory(scenario, index)`` builds a follower (a picklable callable or
    ``"module:attr"``; None: the scenario's law). ``credentials``: the run id (None: a new one)
    and secret (None: a fresh ``secrets.token_bytes(32)``, handed to the agents through the
    spawn pipe only). ``on_start(info)`` once every process is started (run_id, prefix,
    endpoint, endpoints, processes); ``progress`` as ``Coordinator``'s. ``output``: the run
    directory (manifest with ``complete: false`` as soon as the processes start; a failed run
    keeps its error and the survivors' records, ``partial.npz``) and the rerun recording
    (non-strict: it never changes or stops the run). Raises ``OptionError`` before anything
    starts, ``TransportError`` subclasses naming agent and tick, ``KeyboardInterrupt`` /
    ``RunAborted`` on Ctrl-C / SIGTERM; no child outlives it.
    """
    per = check_launch(scenario, topology, output)
    credentials = credentials.named()
    if credentials.secret is None:
        credentials = Credentials(credentials.id, codec.new_secret())
    prestart()          # the agents' fork server imports while this process goes on
    frame = RunFrame(scenario, output, run_id=credentials.id, processes=[])
    with frame:
        live = LiveRecording(output.recording, scenario, credentials.id) if output.recording else None
        if live is not None:
            frame.on_abort.append(lambda: live.close(None))
        warm_kernel_cache(agent_factory, scenario, status=progress.say)
        if per > 1 and agent_factory_for(agent_factory, scenario) is FollowerAgent:
            group_step.warm(scenario)       # the groups' step, compiled once here, loaded by each process
        with Sessions(scenario, topology, clock.sync) as top:
            def spec(i: int) -> NodeSpec:
                return NodeSpec(i, credentials, agent_factory, clock, topology.mode, connect=top.agent_connect[i],
                                listen=top.agent_listen[i], recording=live.agent_options(i) if live else None)

            agents = AgentProcesses(scenario, per, spec, top.processes)
            kernel = _KernelBytes(top.kernel_ports)
            frame.coord = coord = Coordinator(
                top.session, scenario, run_id=credentials.id, secret=credentials.secret, clock=clock,
                progress=progress, hooks=CoordinatorHooks(kernel.after_ticks, kernel.before_stop, agents.kill_crashed),
                broadcast_length=broadcast_length(agent_factory_for(agent_factory, scenario), scenario))
            ok = False
            try:
                progress.say(f"starting {len(agents.groups)} processes")
                agents.start(coord)
                if output.figures and frame.rundir is not None:   # after the agents' fork server, not beside it
                    prewarm(busy=True)
                _announce(frame.rundir, on_start, credentials.id, top, topology.mode, clock.sync,
                          per_process=per_process_note(scenario, topology.agents_per_process, per))
                report = coord.run()
                ok = True
            finally:
                agents.reap(ok)
    run = frame.run(report, endpoint=top.endpoint, processes=top.processes)
    if live is not None:
        run.recording = live.close(run.sim_result(scenario))
    return frame.finish(run, top.processes)


def per_process_note(scenario, asked, per: int) -> dict:
    """The manifest's ``agents_per_process``: what was asked, the K used, the processes and,
    for ``"auto"``, the cores and the rule that chose K."""
    n = int(scenario.n_followers)
    note: dict = {"asked": asked, "k": per, "processes": -(-n // per)}
    if asked == AUTO:
        note.update(cores=usable_cores(), rule="auto_per_process: one process per follower up to "
                    f"{AUTO_ALONE_PER_CORE} followers per core, else {AUTO_PROCESSES_PER_CORE} "
                    "processes per core sharing the followers evenly (none under crash faults)")
    return note


def _announce(rundir, on_start, run_id: str, top: Sessions, mode: str, sync: str, per_process: dict) -> None:
    """Every process is started: the manifest (still incomplete) and ``on_start``."""
    if rundir is not None:
        rundir.write_manifest(router_endpoint=top.endpoint, plane_endpoints=top.endpoints,
                              transport_mode=mode, sync=sync, processes=top.processes,
                              agents_per_process=per_process)
    if on_start is not None:
        on_start({"run_id": run_id, "prefix": Keys(run_id).prefix, "endpoint": top.endpoint,
                  "endpoints": None if top.endpoints is None else dict(top.endpoints),
                  "processes": [dict(p) for p in top.processes]})
