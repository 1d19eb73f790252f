"""Start a whole distributed run on this machine: router, coordinator and one process per agent.

Two topologies. ``peer``: the launcher's coordinator session and every agent
listen on their own free loopback port; each agent connects to the coordinator and to the
agents it exchanges states with, so grants, states and acknowledgements all take one hop.
``client`` (the default; as fast at N = 4 and faster at N = 16 on a 2-core machine, where
the mesh's extra sockets and threads cost more CPU than the saved hop): the launcher process hosts the Zenoh router (a session in router mode listening
on ``tcp/127.0.0.1:<free port>``) and the coordinator, which uses that router session
directly; states take two hops (agent -> router -> agent). With ``connect`` it instead joins
an existing router as a client. Every follower runs in a fresh process (``multiprocessing``
"spawn" context: a new interpreter, never a fork of a process holding a Zenoh session) that
opens its own client session.

Authenticity: the launcher makes a per-run secret (``secrets.token_bytes(32)``) and hands it
to each agent inside the spawn ``spec`` dict, which ``multiprocessing`` pickles through the
pipe it opens to the new interpreter: never on a command line, in the environment or on disk.
Every message is sealed with it (``runtime/codec.py``). Before spawning, the launcher steps a
throwaway agent once so that the numba kernel is compiled into the on-disk cache by one
process, and the N agents load it instead of compiling it in parallel.

Every started process is recorded (role and pid) for the manifest. Ctrl-C, SIGTERM and any
failure terminate every child within 5 s: SIGTERM first, SIGKILL for stragglers; the agents
also ask the kernel for SIGTERM when the launcher dies (``PR_SET_PDEATHSIG``) and exit by
themselves when the coordinator's liveliness token goes.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import os
import secrets
import socket
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from zenform.runtime import codec, transport
from zenform.runtime.agent_process import (DEFAULT_FACTORY, agent_group_main, agent_main,
                                           check_sync, initial_broadcasts, resolve_factory, warm_up)
from zenform.runtime.coordinator import Coordinator
from zenform.runtime.errors import AgentLost, RunAborted
from zenform.runtime.keys import Keys, check_run_id
from zenform.runtime.traffic import build_traffic

TERMINATE_GRACE = 2.0   # SIGTERM -> SIGKILL; with the final join this stays within 5 s


@dataclass
class DistributedRun:
    """What a distributed run produced, for the run-directory writer."""

    run_id: str
    prefix: str
    endpoint: str
    processes: list[dict]
    histories: dict[int, dict] = field(repr=False)
    trigger_ticks: dict[int, list[int]] = field(repr=False)
    traffic: dict = field(repr=False)
    wall_s: float = 0.0
    timing: dict = field(default_factory=dict)
    metrics: dict | None = field(default=None, repr=False)
    fault_events: object = field(default=None, repr=False)   # (M, 6) faults.EVENT_FIELDS or None
    recording: dict | None = None        # where the rerun recording went (``recording=``)

    def sim_result(self, scenario):
        """The histories as a ``SimResult`` (the same type the reference engine returns)."""
        from zenform.runtime.result import SimResult
        n = len(self.histories)
        return SimResult.from_histories(scenario, [self.histories[i] for i in range(n)],
                                        [self.trigger_ticks[i] for i in range(n)],
                                        info={"engine": "distributed", "run_id": self.run_id})


def check_agents_per_process(scenario, k: int | None) -> int:
    """``agents_per_process`` as an int >= 1 (None: 1, one process per follower); a
    ``ValueError`` for K > 1 with crash faults, whose SIGKILL would take K agents down."""
    per = 1 if k is None else int(k)
    if per < 1 or (k is not None and per != k):
        raise ValueError(f"agents_per_process {k!r}: give a whole number >= 1")
    if per > 1 and not getattr(scenario, "plain", True):
        from zenform.runtime import faults
        if faults.crash_ticks(scenario):
            raise ValueError(f"[faults] crash needs one process per agent (a crash is a SIGKILL of "
                             f"the agent's process, which would take all {per} agents it hosts): "
                             f"drop --agents-per-process or the crash faults")
    return per


def new_run_id() -> str:
    return time.strftime("r%Y%m%dT%H%M%S") + "-" + secrets.token_hex(3)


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


class _ChildMonitor(threading.Thread):
    """Reports an agent process that exits before the run is over to the coordinator."""

    def __init__(self, procs: list, coordinator: Coordinator, hosted: list[list[int]] | None = None):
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
                p.join(timeout=1.0)
                lost = [i for i in self.hosted[q] if i not in self.expected]
                if not self.stop.is_set() and lost:
                    also = f" (hosting agents {', '.join(map(str, self.hosted[q]))})" if len(self.hosted[q]) > 1 else ""
                    self.coordinator.fail(AgentLost(
                        lost[0], self.coordinator.tick,
                        f"its process (pid {p.pid}){also} exited with code {p.exitcode}"))


def run_distributed(scenario, *, agent_factory: Callable | str = DEFAULT_FACTORY, out_dir=None,
                    connect: str | list[str] | None = None, run_id: str | None = None,
                    progress: Callable[[dict], None] | None = None, progress_interval: float = 0.5,
                    startup_timeout: float = 120.0, wait_timeout: float = 10.0,
                    on_start: Callable[[dict], None] | None = None, figures: bool = True,
                    overwrite: bool = False, mode: str = "client", tol: float | None = None,
                    secret: bytes | None = None, warm: bool = True,
                    recording: dict | None = None,
                    agents_per_process: int | None = None, sync: str = "coordinator") -> DistributedRun:
    """Run ``scenario`` with one OS process per follower, in lock-step over Zenoh.

    ``agents_per_process`` K (scale mode, K > 1): each process hosts K followers (the last
    one fewer), every one still its own Zenoh participant (own session, liveliness tokens,
    subscriptions and publishers, one thread each: ``agent_process.run_agent_group``), so
    messages, traffic counts and results are those of one process per follower; the
    manifest lists each such process as ``{"role": "agents", "indices": [...], "pid": ...}``.
    Crash faults (a SIGKILL of the agent's process) are refused in scale mode (ValueError).

    ``sync``: ``"coordinator"`` (the default: every tick starts on the coordinator's grant)
    or ``"neighbours"`` (after the coordinator's first grant every agent starts tick k once
    its neighbours' messages of tick k-1 are in: a state, or a quiet note from a neighbour
    that did not broadcast; one hop per tick instead of two; plain scenarios only,
    ``agent_process.check_sync``). Results are bit-identical either way.

    ``agent_factory(scenario, index)`` builds a follower (a picklable callable or
    ``"module:attr"``). ``connect``: an existing router's endpoint; otherwise this process
    becomes the router on a free loopback port. ``on_start(info)`` is called once every
    process is started (``info``: run_id, prefix, endpoint, processes), e.g. to write the
    manifest with ``complete: false``. ``progress(d)`` gets, about every
    ``progress_interval`` s: tick, n_ticks, sim_time, ticks_per_s, state_messages,
    state_bytes, sync_messages. ``out_dir``: if given, the run directory is written there
    (``zenform.runtime.rundir.RunDir``, engine "distributed"): the manifest with
    ``complete: false``, run id, key prefix, router endpoint and every process as soon as
    they are started, the results and ``traffic.json`` at the end (``figures`` and
    ``overwrite`` go to it); a failed run leaves the manifest incomplete with the error.
    ``mode``: ``"client"`` (the default: a star through the router this process hosts; the
    fastest at N = 16 and as fast at N = 4 on the 2-core machine, bench/results/runtime.json)
    or ``"peer"`` (without ``connect``: this process and every agent
    listen on their own free loopback port; each agent connects to the coordinator and to
    the lower-numbered agents it exchanges states with, so states take one hop). Raises ``TransportError`` subclasses naming agent and tick; ``KeyboardInterrupt`` /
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
    """
    run_id = check_run_id(run_id or new_run_id())
    keys = Keys(run_id)
    n = int(scenario.n_followers)
    t_start = time.monotonic()
    rundir = None
    if out_dir is not None:
        from zenform.runtime.rundir import RunDir
        rundir = RunDir(out_dir, scenario, "distributed", overwrite=overwrite,
                        extra={"run_id": run_id, "key_prefix": keys.prefix, "processes": []})
    hosted = connect is None
    processes: list[dict] = []
    previous_term = None
    in_main = threading.current_thread() is threading.main_thread()
    if in_main:
        def on_term(signum, frame):
            raise RunAborted(f"terminated by signal {signum}")
        previous_term = signal.signal(signal.SIGTERM, on_term)

    if mode not in ("peer", "client"):
        raise ValueError(f"mode {mode!r} is neither 'peer' nor 'client'")
    per = check_agents_per_process(scenario, agents_per_process)
    check_sync(scenario, sync)
    if mode == "peer" and not hosted:
        raise ValueError("peer mode starts its own mesh on loopback; an existing router (--connect) "
                         "needs --mode client")
    procs: list = []
    monitor = None
    ok = False
    secret = codec.new_secret() if secret is None else secret
    coord_box: list = []
    live = _LiveRecording(recording, scenario, run_id) if recording else None
    try:
        if warm:
            _warm_kernel_cache(agent_factory, scenario)
        agent_listen: list = [None] * n
        if mode == "peer":
            session, endpoint = transport.open_listening("peer")
            agent_listen = [transport.loopback_endpoint() for _ in range(n)]
            linked = _linked(scenario)
            agent_connect = [[endpoint] + [agent_listen[j] for j in sorted(linked[i]) if j < i]
                             for i in range(n)]
            kernel_ports = [transport.port_of(e) for e in [endpoint] + agent_listen]
            processes.append({"role": "coordinator", "pid": os.getpid(), "endpoint": endpoint})
        else:
            if hosted:
                session, endpoint = transport.open_listening("router")
                processes.append({"role": "router", "pid": os.getpid(), "endpoint": endpoint})
            else:
                endpoint = connect if isinstance(connect, str) else connect[0]
                session = transport.open_client(connect)
            ep_list = [endpoint] if hosted else ([connect] if isinstance(connect, str) else list(connect))
            agent_connect = [ep_list] * n
            kernel_ports = [transport.port_of(endpoint)] if hosted else []
            processes.append({"role": "coordinator", "pid": os.getpid()})
        with session:
            kernel_box: dict = {}

            def sample_after_ticks():
                if kernel_ports:
                    kernel_box["after_last_tick"] = transport.tcp_bytes_on_ports(kernel_ports)

            def sample_kernel():
                if not kernel_ports or kernel_box.get("after_last_tick") is None:
                    return None
                end = transport.tcp_bytes_on_ports(kernel_ports)
                if end is None:
                    return None
                return {**kernel_box["after_last_tick"], "total_with_results": end["total"]}

            def kill_crashed(a: int, k: int) -> dict:
                """Fault injection: the agent's crash is a real SIGKILL of its process
                (one process per agent: scale mode refuses crash faults)."""
                p = procs[a]
                monitor.expected.add(a)
                os.kill(p.pid, signal.SIGKILL)
                p.join(timeout=5.0)
                deadline = time.monotonic() + 5.0   # the child monitor may be reaping it too
                while p.exitcode is None and time.monotonic() < deadline:
                    time.sleep(0.01)
                for entry in processes:
                    if entry.get("role") == "agent" and entry.get("index") == a:
                        entry.update(crashed=True, killed_at_tick=k, signal="SIGKILL")
                return {"pid": p.pid, "signal": "SIGKILL", "exitcode": p.exitcode}

            coord = Coordinator(session, scenario, run_id=run_id, startup_timeout=startup_timeout,
                                wait_timeout=wait_timeout, progress=progress,
                                progress_interval=progress_interval,
                                after_ticks=sample_after_ticks, before_stop=sample_kernel,
                                on_crash=kill_crashed, secret=secret, sync=sync)
            coord_box.append(coord)
            ctx = mp.get_context("spawn")
            try:
                hosted_by = [list(range(s, min(s + per, n))) for s in range(0, n, per)]
                for group in (hosted_by if per > 1 else []):
                    agents = []
                    for i in group:
                        a = {"index": i, "connect": agent_connect[i], "listen": agent_listen[i]}
                        if live is not None and live.agent_spec(i) is not None:
                            a["recording"] = live.agent_spec(i)
                        agents.append(a)
                    spec = {"scenario": scenario, "agents": agents, "run_id": run_id, "secret": secret,
                            "mode": mode, "agent_factory": agent_factory,
                            "wait_timeout": wait_timeout, "startup_timeout": startup_timeout,
                            "sync": sync, "die_with_parent": True}
                    p = ctx.Process(target=agent_group_main, args=(spec,),
                                    name=f"zenform-agents-{group[0]}-{group[-1]}")
                    p.start()
                    procs.append(p)
                    entry = {"role": "agents", "indices": group, "pid": p.pid}
                    if mode == "peer":
                        entry["endpoints"] = [agent_listen[i] for i in group]
                    processes.append(entry)
                for i in (range(n) if per == 1 else []):
                    spec = {"scenario": scenario, "index": i, "run_id": run_id, "secret": secret,
                            "connect": agent_connect[i], "listen": agent_listen[i], "mode": mode,
                            "agent_factory": agent_factory,
                            "wait_timeout": wait_timeout, "startup_timeout": startup_timeout,
                            "sync": sync, "die_with_parent": True}
                    if live is not None and live.agent_spec(i) is not None:
                        spec["recording"] = live.agent_spec(i)
                    p = ctx.Process(target=agent_main, args=(spec,), name=f"zenform-agent-{i}")
                    p.start()
                    procs.append(p)
                    processes.append({"role": "agent", "index": i, "pid": p.pid,
                                      **({"endpoint": agent_listen[i]} if agent_listen[i] else {})})
                monitor = _ChildMonitor(procs, coord, hosted_by if per > 1 else None)
                monitor.start()
                if rundir is not None:
                    rundir.write_manifest(router_endpoint=endpoint, transport_mode=mode, sync=sync,
                                          processes=processes)
                if on_start is not None:
                    on_start({"run_id": run_id, "prefix": keys.prefix, "endpoint": endpoint,
                              "processes": [dict(p) for p in processes]})
                report = coord.run()
                monitor.stop.set()
                ok = True
            finally:
                if monitor is not None:
                    monitor.stop.set()
                _reap(procs, grace=3.0 if ok else 0.0)
    except BaseException as exc:
        if live is not None:
            live.close(None)
        if rundir is not None:
            rundir.fail(exc)
            if coord_box and coord_box[0].partial:
                _write_partial(rundir, coord_box[0])
        raise
    finally:
        if in_main and previous_term is not None:
            signal.signal(signal.SIGTERM, previous_term)

    run = assemble_run(scenario, report, endpoint=endpoint, processes=processes,
                       wall_s=time.monotonic() - t_start)
    if live is not None:
        run.recording = live.close(run.sim_result(scenario))
    if rundir is not None:
        _finish_rundir(rundir, scenario, run, processes, figures, tol)
    return run


def _finish_rundir(rundir, scenario, run: "DistributedRun", processes: list[dict], figures: bool,
                   tol: float | None) -> None:
    """The end of a distributed run's directory: processes, results, traffic, faults."""
    from zenform.runtime.metrics import DEFAULT_TOL

    rundir.write_manifest(processes=processes)
    run.metrics = rundir.finish(run.sim_result(scenario), traffic=run.traffic, figures=figures,
                                tol=DEFAULT_TOL if tol is None else tol,
                                info={"timing": run.timing, "wall_s": run.wall_s})
    _write_faults(rundir.path, scenario, run)


class _LiveRecording:
    """The launcher's side of a live rerun recording: opens its own stream (the blueprint,
    the leader; after the run the formation polygon), tells each agent where to log, and for
    an ``.rrd`` merges the per-process parts into the file at the end. Never raises."""

    def __init__(self, recording: dict, scenario, run_id: str):
        import tempfile
        import warnings

        from zenform.runtime import recording as rec_mod   # analytics off, then rerun

        self.mod, self.scenario, self.run_id = rec_mod, scenario, run_id
        self.options = {k: recording[k] for k in ("stride", "trail") if recording.get(k) is not None}
        self.rrd = recording.get("rrd")
        self.parts_dir = None
        self.connect = recording.get("connect")
        self.stream = None
        try:
            if self.rrd is not None:
                out = os.path.abspath(str(self.rrd))
                self.rrd = out
                self.parts_dir = tempfile.mkdtemp(prefix=".zenform-rrd-", dir=os.path.dirname(out) or ".")
                self.stream = rec_mod.open_stream(run_id, rrd=os.path.join(self.parts_dir, "launcher.rrd"))
            elif recording.get("spawn"):
                port = int(recording.get("port", 9876))
                self.stream = rec_mod.open_stream(run_id, spawn=False)
                self.stream.spawn(port=port)
                self.connect = f"rerun+http://127.0.0.1:{port}/proxy"
            else:
                self.stream = rec_mod.open_stream(run_id, connect=self.connect)
            self.stream.send_recording_name(f"{getattr(scenario, 'name', 'run')} (distributed {run_id})")
            rec_mod.log_shared(self.stream, scenario, stride=int(self.options.get("stride", rec_mod.DEFAULT_STRIDE)))
        except Exception as exc:  # noqa: BLE001
            warnings.warn(f"rerun recording: {type(exc).__name__}: {exc}; the run continues", RuntimeWarning)

    def agent_spec(self, i: int) -> dict | None:
        if self.parts_dir is not None:
            return {"rrd": os.path.join(self.parts_dir, f"agent-{i}.rrd"), **self.options}
        if self.connect is not None:
            return {"connect": self.connect, **self.options}
        return None

    def close(self, result) -> dict:
        """Log the parts that need the whole run (``result``; None after a failure), flush,
        and merge an ``.rrd``. Returns {"rrd": FILE} or {"connect": URL} (+ "error")."""
        import shutil
        import warnings

        out: dict = {"rrd": self.rrd} if self.rrd is not None else {"connect": self.connect}
        try:
            if self.stream is not None:
                if result is not None:
                    self.mod.log_shared(self.stream, self.scenario, result,
                                        stride=int(self.options.get("stride", self.mod.DEFAULT_STRIDE)))
                if self.parts_dir is not None:
                    self.stream.flush()
                else:                       # a viewer that went away must not hold us up
                    self.stream.flush(timeout_sec=3.0)
                self.stream.disconnect()
                self.stream = None
            if self.parts_dir is not None:
                parts = sorted(os.path.join(self.parts_dir, f) for f in os.listdir(self.parts_dir)
                               if f.endswith(".rrd"))
                self.mod.merge_rrd(parts, self.rrd)
                shutil.rmtree(self.parts_dir, ignore_errors=True)
                self.parts_dir = None
        except Exception as exc:  # noqa: BLE001
            out["error"] = f"{type(exc).__name__}: {exc}"
            where = f" (the parts are kept in {self.parts_dir})" if self.parts_dir else ""
            warnings.warn(f"rerun recording: {out['error']}{where}", RuntimeWarning)
        return out


def _warm_kernel_cache(agent_factory, scenario) -> None:
    """Step a throwaway follower once in this process, so that a JIT-compiled kernel (numba,
    ``cache=True``) is in the on-disk cache before N agents start and load it, instead of
    compiling it N times at once (a fresh clone: ~64 s of start-up with 4 agents on 2 cores)."""
    import numpy as np
    factory = resolve_factory(agent_factory)
    if int(scenario.n_followers) == 0:
        return
    nbrs = tuple(int(j) for j in factory(scenario, 0).neighbours)
    init = initial_broadcasts(factory, scenario, nbrs)
    held = np.array([init[j] for j in nbrs], dtype=np.float64).reshape(len(nbrs), 6)
    warm_up(factory, scenario, 0, held)


def _write_partial(rundir, coord) -> None:
    """The records the agents handed over when the run was aborted: ``partial.npz`` holds
    ``<field>.<i>`` (each agent's history arrays, NaN past its last tick) and
    ``trigger_ticks.<i>``; the manifest (still ``complete: false``) says what is there."""
    import io

    import numpy as np

    from zenform.runtime.rundir import atomic_write_bytes
    arrays = {}
    for i, r in sorted(coord.partial.items()):
        for name, a in r.history.items():
            arrays[f"{name}.{i}"] = a
        arrays[f"trigger_ticks.{i}"] = np.asarray(r.trigger_ticks, dtype=np.int64)
    bio = io.BytesIO()
    np.savez_compressed(bio, **arrays)
    atomic_write_bytes(rundir.path / "partial.npz", bio.getvalue())
    rundir.write_manifest(partial={
        "file": "partial.npz", "agents": sorted(coord.partial),
        "last_tick": {str(i): r.counters.get("last_tick") for i, r in sorted(coord.partial.items())},
        "coordinator_tick": coord.tick,
        "rejected": {"coordinator": coord.codec.counts(),
                     **{f"agent {i}": r.counters.get("rejected", {}) for i, r in sorted(coord.partial.items())}}})


def _write_faults(path, scenario, run: DistributedRun) -> None:
    """``faults.npz`` and the fault totals in ``traffic.json`` (faulted runs only)."""
    if run.fault_events is None:
        return
    from zenform.runtime import faults
    totals = faults.write_record(path, scenario, run.fault_events,
                                 extra={"crashed": run.traffic.get("crashed", [])})
    run.traffic.update(totals)


def _linked(scenario) -> list[set[int]]:
    """For each follower, the followers it hears or that hear it."""
    import numpy as np
    a = np.asarray(scenario.adjacency) > 0
    n = a.shape[0]
    return [{int(j) for j in range(n) if j != i and (a[i, j] or a[j, i])} for i in range(n)]


def assemble_run(scenario, report, *, endpoint: str, processes: list[dict],
                 wall_s: float) -> DistributedRun:
    """A ``DistributedRun`` (histories, trigger ticks, traffic, timing) from the coordinator's
    report; also what a multi-host ``zenform coordinator`` uses after ``run_coordinator``."""
    run_id = report.run_id
    counters = {i: r.counters for i, r in report.results.items()}
    traffic = build_traffic(scenario, run_id, counters, report.counters, report.kernel)
    ticks_s = report.counters["ticks_s"]
    timing = {
        "startup_s": report.counters["startup_s"], "ticks_s": ticks_s,
        "ticks_per_s": scenario.n_ticks / ticks_s if ticks_s > 0 else None,
        "coordinator_wait_s": report.counters["wait_s"],
        "coordinator_cpu_s": {k: report.counters[k] for k in ("cpu_main_s", "cpu_other_s")
                              if k in report.counters},
        "agents": {str(i): {k: c[k] for k in ("wait_s", "compute_s", "send_s", "cpu_main_s", "cpu_other_s")
                            if k in c}
                   for i, c in sorted(counters.items())},
    }
    events = None
    if not getattr(scenario, "plain", True):
        from zenform.runtime import faults
        flat = [v for i in sorted(counters) for v in counters[i].get("fault_events", [])]
        events = faults.event_array(faults.crash_events(scenario) + [tuple(flat[r:r + 6])
                                                                     for r in range(0, len(flat), 6)])
        traffic["crashed"] = report.counters.get("crashed", [])
        for c in counters.values():
            c.pop("fault_events", None)
    return DistributedRun(
        run_id=run_id, prefix=Keys(run_id).prefix, endpoint=endpoint, processes=processes,
        histories={i: r.history for i, r in sorted(report.results.items())},
        trigger_ticks={i: list(r.trigger_ticks) for i, r in sorted(report.results.items())},
        traffic=traffic, wall_s=wall_s, timing=timing, fault_events=events)


def coordinate(scenario, *, run_id: str, connect=None, listen=None, out_dir=None,
               progress: Callable[[dict], None] | None = None, startup_timeout: float = 600.0,
               wait_timeout: float = 10.0, figures: bool = True, overwrite: bool = False,
               tol: float | None = None, on_start: Callable[[dict], None] | None = None,
               secret: bytes | None = None, sync: str = "coordinator") -> DistributedRun:
    """The coordinator of a multi-host run (``zenform coordinator``), into a run directory.

    The agents are started elsewhere (``zenform agent --id I --run-id RUN_ID``); this waits
    (``startup_timeout``) for all of them, drives the ticks and writes the run directory.
    ``connect``: the router's endpoint(s); or ``listen``: be the router. Kernel byte counts
    are ``null`` (the router's sockets are not this process's). ``secret``: the run's key,
    shared with the agents out of band (``--secret-file`` / ``$ZENFORM_SECRET``); None uses
    the insecure key derived from the run id (tags then reject garbage, not spoofing).
    ``sync``: as in ``run_distributed``; every agent must be started with the same.
    """
    from zenform.runtime.coordinator import run_coordinator

    run_id = check_run_id(run_id)
    check_sync(scenario, sync)
    keys = Keys(run_id)
    endpoint = (connect if isinstance(connect, str) else (connect or [None])[0]) or \
        (listen if isinstance(listen, str) else (listen or [None])[0])
    processes = [{"role": "coordinator", "pid": os.getpid(), "host": socket.gethostname()}]
    if not connect:
        processes.insert(0, {"role": "router", "pid": os.getpid(), "endpoint": endpoint})
    rundir = None
    if out_dir is not None:
        from zenform.runtime.rundir import RunDir
        rundir = RunDir(out_dir, scenario, "distributed", overwrite=overwrite,
                        extra={"run_id": run_id, "key_prefix": keys.prefix, "router_endpoint": endpoint,
                               "transport_mode": "client", "sync": sync, "processes": processes})
    if on_start is not None:
        on_start({"run_id": run_id, "prefix": keys.prefix, "endpoint": endpoint, "processes": processes})
    t_start = time.monotonic()
    try:
        report = run_coordinator(scenario, run_id=run_id, connect=connect, listen=listen,
                                 startup_timeout=startup_timeout, wait_timeout=wait_timeout,
                                 progress=progress, secret=secret, sync=sync)
    except BaseException as exc:
        if rundir is not None:
            rundir.fail(exc)
        raise
    # the agents ran elsewhere: their pids come back in their counters
    for i in sorted(report.results):
        processes.append({"role": "agent", "index": i, "pid": report.results[i].counters.get("pid"),
                          "remote": True})
    run = assemble_run(scenario, report, endpoint=endpoint, processes=processes,
                       wall_s=time.monotonic() - t_start)
    if rundir is not None:
        _finish_rundir(rundir, scenario, run, processes, figures, tol)
    return run
