"""Commands of the distributed runtime: run, router, coordinator, agent."""

from __future__ import annotations

import time
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from zenform.agents.contract import checked_agent_class
from zenform.cli.common import (
    EXIT_INPUT,
    EXIT_RUNTIME,
    FiguresOpt,
    OutOpt,
    OverwriteOpt,
    ProgressLine,
    ScenarioArg,
    SetOpt,
    StatusLine,
    TolOpt,
    errors_to_exit,
    fail,
    faults_line,
    input_errors,
    is_zenoh_error,
    load,
    zenoh_message,
)
from zenform.cli.zenoh_opts import ZenohConfigOpt, use_zenoh_config
from zenform.runtime.wire import protocol

ConnectOpt = Annotated[list[str] | None, typer.Option(
    "--connect", "-c", help="Zenoh endpoint of a router to join, e.g. tcp/10.0.0.1:7447 (repeatable).")]
RunIdOpt = Annotated[str | None, typer.Option(
    "--run-id", help="Run id: the key prefix zenform/<run-id>/ (1-24 of letters, digits, _ . -).")]
WaitOpt = Annotated[float, typer.Option(
    "--wait-timeout", help="Bounded wait (s) for any message owed within a tick; then a clear error.", min=0.1)]


SecretOpt = Annotated[Path | None, typer.Option(
    "--secret-file", help="The run secret (hex, a file only you can read, chmod 600); else $ZENFORM_SECRET. "
                          "The coordinator creates the file if it does not exist; copy it to every agent host.")]


_NO_SECRET = ("messages are tagged with a key derived from the run id, which rejects garbage but not "
              "a forger")
#: without a secret, what the host plane (``zenform host``, ``run --hosts``) falls back to
NO_HOST_SECRET = ("the host plane and the runs' keys derive from a public constant, which rejects "
                  "garbage but not a forger; give every host and the launcher the same secret file")


def _secret(path: Path | None, *, create: bool, missing: str = _NO_SECRET) -> bytes | None:
    """The run secret from ``--secret-file`` (made here if ``create`` and absent) or
    ``$ZENFORM_SECRET``; None (with a warning) when neither is given."""
    from zenform.runtime.wire import codec

    secret: bytes | None
    try:
        if path is not None:
            if create and not path.exists():
                secret = codec.new_secret()
                codec.write_secret_file(path, secret)
                typer.echo(f"zenform: wrote a new run secret to {path} (mode 600); copy it to every "
                           "agent host and pass --secret-file there", err=True)
                return secret
            return codec.read_secret_file(path)
        secret = codec.secret_from_env()
    except (OSError, ValueError) as exc:
        fail(f"--secret-file: {exc}", EXIT_INPUT)
    if secret is None:
        typer.echo(f"zenform: warning: no --secret-file or $ZENFORM_SECRET: {missing}", err=True)
    return secret


class Mode(str, Enum):
    peer = "peer"
    client = "client"


class Sync(str, Enum):
    coordinator = "coordinator"
    neighbours = "neighbours"


SyncOpt = Annotated[Sync, typer.Option(
    "--sync", help="neighbours (default): after the first grant each follower starts tick k once "
                   "its neighbours' tick notes of tick k-1 (and the states they announce) are in: "
                   "one hop per tick instead of two. coordinator: every tick starts on the "
                   "coordinator's grant. The same results either way, faults and Section 6 "
                   "extensions included. A multi-host run's coordinator and agents must all use the same.")]


PaceOpt = Annotated[float | None, typer.Option(
    "--pace", metavar="R",
    help="Real-time pacing: simulated time advances at R times wall-clock time (1 = real time); "
         "no tick starts before its time, and every tick that ends past its deadline is counted "
         "(traffic.json 'pacing'). Never changes the results. Default: as fast as it goes.")]
PaceTolOpt = Annotated[float | None, typer.Option(
    "--pace-tolerance", metavar="S", help="With --pace: seconds past its deadline a tick may end and "
                                          "still be on time (default 0.001).")]

ModeOpt = Annotated[Mode | None, typer.Option(
    "--mode", help="client (default): every process talks through one router (hosted here "
                   "unless --connect). peer: every process listens on its own loopback port and "
                   "connects to those it talks to (states take one hop, more sockets).")]
RerunOpt = Annotated[bool, typer.Option(
    "--rerun", help="Stream the run live to a rerun viewer started here (every agent logs its part).")]
RerunConnectOpt = Annotated[str | None, typer.Option(
    "--rerun-connect", help="Stream the run live to an open rerun viewer, e.g. "
                            "rerun+http://127.0.0.1:9876/proxy.")]
RrdOpt = Annotated[Path | None, typer.Option(
    "--rrd", help="Save the run as one rerun recording (.rrd) instead, outside the run directory.")]
RerunStrideOpt = Annotated[int, typer.Option(
    "--rerun-stride", help="Log 3-D geometry every N-th tick (time series and trigger events: every one).", min=1)]
PerProcessOpt = Annotated[str, typer.Option(
    "--agents-per-process", metavar="K|auto",
    help="Scale mode: host K followers per OS process (one thread and one Zenoh session per "
         "plane each; every follower is still its own participant on its own keys). 1 "
         "(default): one process each; auto: K from the followers and the cores (stated in "
         "the manifest).")]
HostsOpt = Annotated[str | None, typer.Option(
    "--hosts", metavar="NAMES",
    help="Place the followers on these `zenform host` daemons (comma-separated names; round "
         "robin, or the scenario's [deploy] place) and coordinate from here; needs --connect. "
         "Default with --connect: the scenario's [deploy] hosts, if any.")]
RouterListenOpt = Annotated[list[str] | None, typer.Option(
    "--listen", "-l", help="Be the router yourself, listening here (instead of --connect).")]
JoinTimeoutOpt = Annotated[float, typer.Option(
    "--startup-timeout", help="How long (s) to wait for every agent to join.", min=0.1)]
IndexOpt = Annotated[int, typer.Option("--id", help="Follower index, 0 .. N-1.", min=0)]
GivenRunIdOpt = Annotated[str, typer.Option("--run-id", help="The run id the coordinator printed.")]
AgentModeOpt = Annotated[Mode, typer.Option("--mode", help="client (through a router) or peer.")]
AgentListenOpt = Annotated[list[str] | None, typer.Option(
    "--listen", "-l", help="Peer mode: the endpoint this agent listens on.")]
GrantTimeoutOpt = Annotated[float, typer.Option(
    "--startup-timeout", help="How long (s) to wait for the coordinator's first grant.", min=0.1)]


def _clock(sync: Sync, wait_timeout: float, startup_timeout: float, pace: float | None = None,
           pace_tolerance: float | None = None):
    """The run's ``ClockOptions`` from the options (exit 2 for a bad pace)."""
    from zenform.runtime.lockstep.options import ClockOptions, Pacing, Timeouts

    with input_errors():
        pacing = Pacing(pace, pace_tolerance)
    if pace_tolerance is not None and pace is None:
        fail("--pace-tolerance: give --pace R too", EXIT_INPUT)
    return ClockOptions(sync.value, Timeouts(startup_timeout, wait_timeout), pacing)


def _check_run_id(run_id: str | None) -> str | None:
    from zenform.runtime.wire.keys import check_run_id

    if run_id is not None:
        with input_errors("--run-id"):
            check_run_id(run_id)
    return run_id


def _check_endpoints(option: str, endpoints: list[str] | None) -> list[str]:
    for e in endpoints or []:
        if "/" not in e:
            fail(f"{option} {e!r}: a Zenoh endpoint looks like tcp/HOST:PORT", EXIT_INPUT)
    return list(endpoints or [])


def _recording(rerun: bool, rerun_connect: str | None, rrd: Path | None, stride: int):
    """The rerun recording the options ask for, or None (exit 2 for more than one)."""
    from zenform.runtime.recording.options import RecordingOptions

    if not rerun and rerun_connect is None and rrd is None:
        return None
    with input_errors():
        return RecordingOptions(None if rrd is None else str(rrd), rerun, rerun_connect, stride=stride)


class _RunProgress(ProgressLine):
    """The shared live line, with the coordinator's own tick rate (start-up excluded)."""

    def update(self, d: dict) -> None:
        self.t0 = time.perf_counter() - (d["tick"] / d["ticks_per_s"] if d["ticks_per_s"] else 0.0)
        self(d["tick"], d["n_ticks"], d["state_messages"],
             f", {d['state_bytes']:,} B payload (control plane), {d['sync_messages']:,} clock-plane msgs")


def _progress(tick: float, label: str, status: StatusLine | None = None):
    """The coordinator's listeners: its progress dicts as the live line (simulated time,
    ticks/s, messages, bytes) and its start-up phases as ``status``."""
    from zenform.runtime.lockstep.options import Progress

    return Progress(_RunProgress(tick, label).update, status=status)


def _summary(path: Path, run, wall_s: float | None = None) -> str:
    """One line: convergence, messages, processes, tick rate and the wall time (``wall_s``:
    the command's own, figures included; else the run's)."""
    m, t = run.metrics, run.traffic
    conv = m["convergence_time"]
    conv_s = "not reached" if conv is None else f"{conv:.3f} s"
    tps = run.timing.get("ticks_per_s")
    hosts = [p for p in run.processes if p.get("role") in ("agent", "agents")]
    n_agents = run.traffic["n_followers"]
    procs = (f"{n_agents} agent processes" if len(hosts) == n_agents
             else f"{n_agents} agents in {len(hosts)} process{'es' if len(hosts) != 1 else ''}")
    from zenform.runtime.results.traffic_model import kernel_summary, plane_summary

    kernel = kernel_summary(t)
    return (f"{path}: convergence {conv_s}, {plane_summary(t)}{', ' + kernel if kernel else ''}; "
            f"{procs}, {tps or 0:.0f} ticks/s, {run.wall_s if wall_s is None else wall_s:.1f} s wall")


def _report(path: Path, run, sc, wall_s: float | None = None) -> None:
    """What a finished run prints: the summary, the pacing, the faults, where the recording went."""
    from zenform.runtime.lockstep.pacing import describe

    typer.echo(_summary(path, run, wall_s))
    if run.traffic.get("pacing") is not None:
        typer.echo(describe(run.traffic["pacing"]))
    if sc.faults.active:
        typer.echo(faults_line(run.traffic))
    if run.recording:
        where = run.recording.get("rrd") or run.recording.get("connect")
        if run.recording.get("error"):
            typer.echo(f"zenform: the rerun recording is incomplete: {run.recording['error']}", err=True)
        elif run.recording.get("rrd"):
            typer.echo(f"rerun recording: {where} (open it with: rerun {where})")
        else:
            typer.echo(f"rerun recording streamed to {where}")


def run(scenario: ScenarioArg, set_: SetOpt = None, out: OutOpt = None, connect: ConnectOpt = None,
        mode: ModeOpt = None, run_id: RunIdOpt = None, tol: TolOpt = 0.01, figures: FiguresOpt = True,
        overwrite: OverwriteOpt = False, wait_timeout: WaitOpt = protocol.WAIT_TIMEOUT, rerun: RerunOpt = False,
        rerun_connect: RerunConnectOpt = None, rrd: RrdOpt = None, rerun_stride: RerunStrideOpt = 10,
        agents_per_process: PerProcessOpt = "1", sync: SyncOpt = Sync(protocol.DEFAULT_SYNC), hosts: HostsOpt = None,
        secret_file: SecretOpt = None, zenoh_config: ZenohConfigOpt = None, pace: PaceOpt = None,
        pace_tolerance: PaceTolOpt = None) -> None:
    """Run with one OS process per follower over Zenoh.

    The followers step in lock-step; the run directory has the layout of zenform sim and,
    for the same scenario, the same numbers to the bit.
    """
    if hosts is None and not connect:     # agents here: their fork server imports meanwhile
        from zenform.runtime.launch.agent_server import prestart
        prestart()
    from zenform.runtime.hosts.launch import launch
    from zenform.runtime.launch.options import Credentials, Hosts, Output, Topology
    from zenform.runtime.launch.outcome import DISTRIBUTED
    from zenform.runtime.results.rundir import default_run_dir

    with input_errors():
        topology = Topology("client" if mode is None else mode.value, tuple(connect or ()),
                            agents_per_process=agents_per_process)
    _check_run_id(run_id)
    clock = _clock(sync, wait_timeout, protocol.LOCAL_STARTUP_TIMEOUT, pace, pace_tolerance)
    recording = _recording(rerun, rerun_connect, rrd, rerun_stride)
    use_zenoh_config(zenoh_config)
    with errors_to_exit():
        sc = load(scenario, set_)
        checked_agent_class(sc)       # a bad law, parameter or graph: exit 2 before anything is written
    with input_errors():
        topology = topology.on(sc, None if hosts is None else Hosts.parse(hosts))
    secret = _secret(secret_file, create=False, missing=NO_HOST_SECRET) if topology.hosts else None
    with errors_to_exit():
        path = Path(out) if out else default_run_dir(sc, DISTRIBUTED)
        t0 = time.perf_counter()
        result = launch(sc, topology=topology, clock=clock, output=Output(path, overwrite, figures, tol, recording),
                        progress=_progress(sc.time.tick, "run ", StatusLine("run: ")),
                        credentials=Credentials(run_id, secret))
    _report(path, result, sc, time.perf_counter() - t0)


def router(listen: Annotated[list[str], typer.Option(
        "--listen", "-l", help="Endpoint to listen on (repeatable).")] = ["tcp/0.0.0.0:7447"],  # noqa: B006
        zenoh_config: ZenohConfigOpt = None) -> None:
    """Run a Zenoh router for multi-host runs until Ctrl-C."""
    from zenform.runtime.launch.standalone import run_router

    use_zenoh_config(zenoh_config)
    listen = _check_endpoints("--listen", listen)
    where = ", ".join(listen)

    def ready():
        typer.echo(f"zenform router listening on {where} (Ctrl-C stops it)", err=True)

    try:
        run_router(listen, on_ready=ready)
    except Exception as exc:  # zenoh raises its own type for a busy or bad endpoint
        if not is_zenoh_error(exc):
            raise
        fail(f"cannot run a router on {where}: {zenoh_message(exc)}", EXIT_RUNTIME)


def coordinator(scenario: ScenarioArg, connect: ConnectOpt = None, set_: SetOpt = None,
                listen: RouterListenOpt = None, out: OutOpt = None, run_id: RunIdOpt = None, tol: TolOpt = 0.01,
                figures: FiguresOpt = True, overwrite: OverwriteOpt = False,
                wait_timeout: WaitOpt = protocol.WAIT_TIMEOUT,
                startup_timeout: JoinTimeoutOpt = protocol.MULTIHOST_STARTUP_TIMEOUT, secret_file: SecretOpt = None,
                sync: SyncOpt = Sync(protocol.DEFAULT_SYNC), zenoh_config: ZenohConfigOpt = None,
                pace: PaceOpt = None, pace_tolerance: PaceTolOpt = None) -> None:
    """The clock of a multi-host run; writes the run directory.

    Waits for every agent to join, drives the ticks and writes the run directory.
    """
    from zenform.runtime.launch.options import Credentials, Output, Topology, new_run_id
    from zenform.runtime.launch.outcome import DISTRIBUTED
    from zenform.runtime.launch.standalone import coordinate
    from zenform.runtime.results.code_hash import code_hashes, token
    from zenform.runtime.results.rundir import default_run_dir

    topology = Topology(connect=tuple(_check_endpoints("--connect", connect)),
                        listen=tuple(_check_endpoints("--listen", listen)))
    if not topology.connect and not topology.listen:
        fail("give --connect ROUTER_ENDPOINT (or --listen ENDPOINT to be the router)", EXIT_INPUT)
    run_id = _check_run_id(run_id) or new_run_id()
    clock = _clock(sync, wait_timeout, startup_timeout, pace, pace_tolerance)
    use_zenoh_config(zenoh_config)
    with errors_to_exit():
        sc = load(scenario, set_)
    secret = _secret(secret_file, create=True)

    code = token(code_hashes(sc))

    def started(info):
        typer.echo(f"zenform coordinator: run id {info['run_id']} (key prefix {info['prefix']}/); "
                   f"waiting for {sc.n_followers} agents: zenform agent {scenario} --run-id {info['run_id']} "
                   f"--id I --connect ENDPOINT --code-hash {code}", err=True)

    with errors_to_exit():
        path = Path(out) if out else default_run_dir(sc, DISTRIBUTED)
        result = coordinate(sc, credentials=Credentials(run_id, secret), topology=topology, clock=clock,
                            progress=_progress(sc.time.tick, "coordinator "),
                            output=Output(path, overwrite, figures, tol), on_start=started)
    _report(path, result, sc)


def agent(scenario: ScenarioArg, index: IndexOpt, run_id: GivenRunIdOpt, connect: ConnectOpt = None,
          set_: SetOpt = None, mode: AgentModeOpt = Mode.client, listen: AgentListenOpt = None,
          wait_timeout: WaitOpt = protocol.WAIT_TIMEOUT,
          startup_timeout: GrantTimeoutOpt = protocol.MULTIHOST_STARTUP_TIMEOUT, secret_file: SecretOpt = None,
          sync: SyncOpt = Sync(protocol.DEFAULT_SYNC), zenoh_config: ZenohConfigOpt = None,
          code_hash: Annotated[str | None, typer.Option(
              "--code-hash", metavar="ZENFORM.LAW",
              help="The coordinator's code hashes (it prints them): refuse, exit 4, if this host's differ.")] = None,
          ) -> None:
    """One follower of a multi-host run.

    Joins the router, steps when granted and exits at the end of the run.
    """
    import socket

    from zenform.runtime.launch.agent_process import run_agent
    from zenform.runtime.launch.options import Credentials
    from zenform.runtime.launch.spawn import NodeSpec
    from zenform.runtime.results.code_hash import code_hashes, token_mismatch

    connect = _check_endpoints("--connect", connect)
    if not connect:
        fail("give --connect ENDPOINT (the router's, or in peer mode the coordinator's and peers')", EXIT_INPUT)
    _check_run_id(run_id)
    use_zenoh_config(zenoh_config)
    with errors_to_exit():
        sc = load(scenario, set_)
    if index >= sc.n_followers:
        fail(f"--id {index}: the scenario has followers 0..{sc.n_followers - 1}", EXIT_INPUT)
    why = None if code_hash is None else token_mismatch(code_hash, code_hashes(sc), me=f"host {socket.gethostname()}",
                                                        them="the coordinator")
    if why is not None:
        fail(why, EXIT_RUNTIME)
    spec = NodeSpec(index, Credentials(run_id, _secret(secret_file, create=False)), None,
                    _clock(sync, wait_timeout, startup_timeout), mode.value, connect=connect, listen=listen or None)
    with errors_to_exit():
        counters = run_agent(sc, spec)
    typer.echo(f"agent {index}: {counters['state_sent']} state messages sent, "
               f"{sum(counters['delivered_from'].values())} delivered to it, {counters['ack_sent']} acks")


def register(app: typer.Typer) -> None:
    """Add this module's commands to the app."""
    for fn in (run, router, coordinator, agent):
        app.command()(fn)
