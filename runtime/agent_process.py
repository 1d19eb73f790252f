"""One follower agent in its own OS process, driven by the lock-step clock over Zenoh.

Per tick k the agent (1) waits for ``Grant(k, B)`` where B is the set of agents that
broadcast at the end of tick k-1; (2) for every neighbour j in B waits for j's ``State`` of
tick k-1 and holds it; (3) runs ``agent.step(k, held)``; (4) if it triggered, publishes its
``State`` (tick k) and then (5) its ``Ack(k, broadcast, seq)``. ``Grant(n_ticks, B)`` ends the
run: the agent drains the last broadcasts, publishes its ``Result`` and waits for ``Stop``.

Under a fault schedule (``runtime/faults.py``) every owed ``State`` is still received from
the wire, then handed to the agent's ``Inbox``, which drops it, holds it back until its due
tick, or holds it (with the predictor applied), exactly as in the in-process engine. An
agent scheduled to crash before tick ``k_c`` publishes its ``Result`` (its record up to the
crash) when it gets ``Grant(k_c)`` and then waits: the launcher SIGKILLs it.

Entry points: ``run_agent(...)`` (a function, used by ``zenform agent --id I``),
``agent_main(spec)`` (the target of the launcher's spawned processes),
``agent_group_main(spec)`` (scale mode: K agents in one process, one Zenoh session each,
driven round-robin by one thread, ``run_agent_group``) and
``python -m zenform.runtime.agent_process --id I --run-id R --connect E --scenario PATH``.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib
import os
import signal
import socket
import sys
import time
from collections.abc import Callable

import numpy as np
import zenoh

from zenform.runtime import codec, cpu, faults, transport
from zenform.runtime.errors import CoordinatorLost, LockstepTimeout, NeighbourLost, TransportError
from zenform.runtime.keys import Keys

DEFAULT_FACTORY = "zenform.agents.agent:FollowerAgent"


def resolve_factory(factory: Callable | str) -> Callable:
    """A callable ``factory(scenario, index) -> agent``, given itself or as ``"module:attr"``."""
    if callable(factory):
        return factory
    if not isinstance(factory, str) or ":" not in factory:
        raise ValueError(f"agent factory {factory!r} is neither callable nor 'module:attr'")
    mod, _, attr = factory.partition(":")
    obj = importlib.import_module(mod)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def initial_broadcasts(factory: Callable, scenario, indices) -> dict[int, np.ndarray]:
    """The t = 0 broadcasts of ``indices``: known to every listener without a message."""
    return {int(j): np.asarray(factory(scenario, int(j)).initial_broadcast(), dtype=np.float64)
            for j in indices}


def warm_up(factory: Callable, scenario, index: int, held: np.ndarray) -> None:
    """Step a throwaway copy of the agent once, so any JIT compilation (numba) happens
    before the agent declares itself ready, not inside the lock-step wait of tick 0."""
    warm = getattr(factory, "warm_up", None)
    if callable(warm):
        warm(scenario, index)
    elif int(scenario.n_ticks) > 0:
        factory(scenario, index).step(0, held.copy())


def die_with_parent() -> None:
    """Linux: have the kernel send SIGTERM to this process when its parent dies."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() == 1:
            os.kill(os.getpid(), signal.SIGTERM)
    except OSError:
        pass


def listeners_of(scenario, i: int) -> tuple[int, ...]:
    """The followers that hear follower ``i`` (``a_ji > 0``)."""
    a = np.asarray(scenario.adjacency)
    return tuple(int(j) for j in np.flatnonzero(a[:, int(i)] > 0) if j != int(i))


def _wait_for_listeners(session, keys: Keys, me: str, listeners, timeout: float, wd) -> None:
    """Block until the ``alive`` token of every listener is seen (bounded)."""
    import threading

    want, seen, done = set(listeners), set(), threading.Event()

    def on_token(sample: zenoh.Sample) -> None:  # runs on a Zenoh thread: never blocks
        if sample.kind == zenoh.SampleKind.PUT:
            try:
                seen.add(keys.agent_of(str(sample.key_expr)))
            except ValueError:
                return
            if want <= seen:
                done.set()

    if not want:
        return
    sub = session.liveliness().declare_subscriber(keys.all_alive_agents, on_token, history=True)
    try:
        deadline = time.monotonic() + timeout
        while not done.wait(0.05):
            wd.check()
            if time.monotonic() >= deadline:
                missing = ", ".join(f"agent {j}" for j in sorted(want - seen))
                raise LockstepTimeout(sender=missing, receiver=me, tick=0, waited=timeout,
                                      what="start-up: the liveliness token of listener(s)")
    finally:
        sub.undeclare()


#: where ``agent_phases`` pauses: alive token declared; ready; a tick done; Result published
DECLARED, READY, TICK, PUBLISHED = "declared", "ready", "tick", "published"

#: what starts a tick: the coordinator's Grant every tick, or (after tick 0) the neighbours'
#: messages of the tick before (``agent_phases``)
COORDINATOR, NEIGHBOURS = "coordinator", "neighbours"
SYNCS = (COORDINATOR, NEIGHBOURS)
#: neighbour sync: an acknowledgement to the coordinator every this many ticks (progress)
PROGRESS_EVERY = 64


def progress_due(k: int, n_ticks: int) -> bool:
    """Neighbour sync: whether an agent acknowledges tick k to the coordinator."""
    return (k + 1) % PROGRESS_EVERY == 0 or k == n_ticks - 1


def check_sync(scenario, sync: str) -> str:
    """``sync`` if the scenario can run under it (ValueError otherwise): neighbour sync has
    no per-tick grant to carry the fault schedule's crashes and is for plain scenarios."""
    if sync not in SYNCS:
        raise ValueError(f"sync {sync!r} is neither {COORDINATOR!r} nor {NEIGHBOURS!r}")
    if sync == NEIGHBOURS and not getattr(scenario, "plain", True):
        raise ValueError("sync 'neighbours' runs plain scenarios only (no [faults], no Section 6 "
                         "extensions); use the coordinator's clock (--sync coordinator)")
    return sync


def run_agent(scenario, index: int, **options) -> dict:
    """Run follower ``index`` of a distributed run until the coordinator stops it
    (``agent_phases`` driven to its end); returns the agent's counters."""
    phases = agent_phases(scenario, index, **options)
    while True:
        try:
            next(phases)
        except StopIteration as done:
            return done.value


def agent_phases(scenario, index: int, *, run_id: str, connect, secret: bytes | None = None,
                 agent_factory: Callable | str = DEFAULT_FACTORY,
                 wait_timeout: float = 10.0, startup_timeout: float = 60.0, mode: str = "client",
                 listen=None, recording: dict | None = None, sync: str = COORDINATOR):
    """Follower ``index`` of a distributed run as a generator: it runs until the coordinator
    stops it, pausing (``yield``) at the points where another agent of the same thread may
    have to act before this one can go on: ``DECLARED`` (its alive token is out; next it
    waits for its listeners' tokens), ``READY`` (next it waits for the first grant), ``TICK``
    (a tick's ack is sent; next it waits for the next grant) and ``PUBLISHED`` (its Result is
    out; next it waits for Stop). Every wait within a phase is for something the rest of
    the run has already sent, so one thread can drive several agents round-robin
    (``run_agent_group``). The generator's value (``StopIteration.value``) is the counters.

    ``connect``: the router endpoint(s) (``mode="client"``), or in ``mode="peer"`` the
    endpoints of the coordinator and of the agents this one exchanges states with, while it
    listens on ``listen`` itself. ``secret``: the run's key for the message tags (None: the
    insecure key derived from the run id, ``codec.insecure_secret``). Anything arriving that
    is not a valid message of this run is rejected, counted by kind (``counters["rejected"]``)
    and changes nothing. Returns the agent's own counters (its history and trigger ticks go
    to the coordinator as a ``Result``; also, as far as they go, when the run is aborted).
    Raises ``TransportError`` subclasses: ``LockstepTimeout`` naming sender, receiver and
    tick; ``CoordinatorLost``. ``recording``: log this agent's part of the run into the shared
    rerun recording (``open_recorder``); None (the default) imports no rerun at all.

    ``sync``: ``COORDINATOR`` (the default) waits for the coordinator's ``Grant`` every
    tick; ``NEIGHBOURS`` waits for it only at tick 0: from then on tick k starts once every
    neighbour's message of tick k-1 is in, its ``State`` if it broadcast, else its quiet note
    (an ``Ack`` with ``broadcast`` false on its state key), so no tick waits for the
    coordinator; acknowledgements go to the coordinator every ``PROGRESS_EVERY`` ticks and
    at the last tick, for progress. Plain scenarios only (``check_sync``).
    """
    by_neighbours = check_sync(scenario, sync) == NEIGHBOURS
    factory = resolve_factory(agent_factory)
    agent = factory(scenario, int(index))
    i = int(index)
    keys = Keys(run_id)
    cod = codec.Codec(run_id, codec.insecure_secret(run_id) if secret is None else secret)
    reject = cod.reject
    nbrs = tuple(int(j) for j in agent.neighbours)
    row = {j: r for r, j in enumerate(nbrs)}
    init = initial_broadcasts(factory, scenario, nbrs)
    held = np.zeros((len(nbrs), 6), dtype=np.float64)
    for j, r in row.items():
        held[r] = init[j]
    n_ticks = int(scenario.n_ticks)
    me = f"agent {i}"
    warm_up(factory, scenario, i, held)
    rec = open_recorder(recording, scenario, i, run_id)

    c = {"state_sent": 0, "state_bytes": 0, "ack_sent": 0, "ack_bytes": 0,
         "grants_received": 0,
         "delivered_from": {j: 0 for j in nbrs}, "delivered_bytes_from": {j: 0 for j in nbrs},
         "wait_s": 0.0, "compute_s": 0.0, "send_s": 0.0, "pid": os.getpid(),
         "host": socket.gethostname()}
    seq = 0
    last_seq = {j: 0 for j in nbrs}
    pending: dict[int, codec.State | None] = {j: None for j in nbrs}   # j's next state, early
    k = -1
    faulted = not getattr(scenario, "plain", True)
    inbox = faults.Inbox(scenario, i, nbrs, init) if faulted else None
    crash = faults.crash_ticks(scenario) if faulted else {}
    crash_at = crash.get(i)

    def offer_state(j: int, st) -> None:
        """Classify one message from ``agent/<j>/state``: j's next broadcast is kept in
        ``pending[j]``; anything else is rejected by kind."""
        if type(st) is not codec.State:
            reject("unexpected")
        elif st.sender != j:
            reject("sender")
        elif st.seq <= last_seq[j] or pending[j] is not None:
            reject("replay")         # a copy of a broadcast already held or already used
        elif st.seq != last_seq[j] + 1 or st.tick >= n_ticks or st.tick < k - 1:
            reject("tick")
        else:
            pending[j] = st

    def drain(j: int, sub) -> None:
        """Read what waits on a state key this tick does not need (foreign traffic, or j's
        broadcast of the tick being computed, which is kept)."""
        while (sample := sub.try_recv()) is not None:
            try:
                offer_state(j, cod.decode(sample.payload.to_bytes(), codec.MAX_STATE))
            except codec.Rejected as exc:
                reject(exc.kind)

    cpu_start = [None]             # cpu.thread_split() at the first grant

    quiet_at = {j: -1 for j in nbrs}      # the tick of j's last quiet note

    def neighbour_round(k: int, deadline: float) -> list[int]:
        """Neighbour sync: read every neighbour's message of tick k-1, its State (kept in
        ``pending``) or its quiet note; returns the neighbours that broadcast."""
        owed = []
        if k == 0:
            return owed
        for j in nbrs:
            sub = state_subs[j]
            while pending[j] is None and quiet_at[j] != k - 1:
                msg = wd.recv(sub, keys.state(j), deadline, codec.MAX_STATE)
                if msg is None:
                    raise LockstepTimeout(sender=f"agent {j}", receiver=me, tick=k - 1,
                                          waited=wait_timeout, what="state broadcast or quiet note")
                if type(msg) is codec.Ack:
                    if msg.sender != j:
                        reject("sender")
                    elif msg.tick != k - 1 or msg.broadcast or msg.seq != last_seq[j]:
                        reject("replay" if msg.tick < k - 1 else "tick")
                    else:
                        quiet_at[j] = k - 1
                else:
                    offer_state(j, msg)
            if pending[j] is not None:
                owed.append(j)
        return owed

    def record(crashed_at: int | None = None) -> codec.Result:
        c.update(cpu.since(cpu_start[0]))
        if inbox is not None:
            inbox.finish()
            _fault_counters(c, inbox)
        if crashed_at is not None:
            c["crashed_at_tick"] = int(crashed_at)
        counters = dict(c)
        counters["delivered_from"] = {str(j): v for j, v in c["delivered_from"].items()}
        counters["delivered_bytes_from"] = {str(j): v for j, v in c["delivered_bytes_from"].items()}
        counters["rejected"] = cod.counts()
        counters["last_tick"] = int(k)
        return codec.Result(run_id, i, dict(agent.history()),
                            tuple(int(t) for t in agent.trigger_ticks), counters)

    with transport.open_session(mode, listen=listen, connect=connect) as session:
        grant_sub = transport.subscriber(session, keys.grant)
        state_subs = {j: transport.subscriber(session, keys.state(j)) for j in nbrs}
        state_pub = transport.publisher(session, keys.state(i))
        ack_pub = transport.publisher(session, keys.ack(i))
        result_pub = transport.publisher(session, keys.result(i))
        published = [False]
        with transport.Watchdog(session, cod) as wd:
            coordinator_seen = [False]

            coordinator_gone = [False]

            def on_coordinator(sample: zenoh.Sample) -> None:
                if sample.kind == zenoh.SampleKind.PUT:
                    coordinator_seen[0] = True
                elif coordinator_seen[0]:
                    coordinator_gone[0] = True
                    lost = "" if transport.router_connected(session) or mode != "client" else \
                        " (the router is unreachable)"
                    wd.fail(CoordinatorLost(f"{me}: the coordinator's liveliness token disappeared{lost}"))

            live = session.liveliness().declare_subscriber(
                keys.alive_coordinator, zenoh.handlers.FifoChannel(64), history=True)
            wd.watch(live, on_coordinator)
            nbrs_seen: set[int] = set()

            def on_neighbour(sample: zenoh.Sample) -> None:
                """A neighbour's token gone mid-run: stop waiting for its state (the wait
                would last wait_timeout and miss the coordinator's partial-record window).
                Scheduled crashes are the fault schedule's business, not a failure."""
                try:
                    j = keys.agent_of(str(sample.key_expr))
                except ValueError:
                    return
                if j not in state_subs:
                    return
                if sample.kind == zenoh.SampleKind.PUT:
                    nbrs_seen.add(j)
                elif j in nbrs_seen and j not in crash and 0 <= k < n_ticks:
                    wd.fail(NeighbourLost(f"{me}: neighbour agent {j} disappeared at tick {k}"))

            nbr_live = session.liveliness().declare_subscriber(
                keys.all_alive_agents, zenoh.handlers.FifoChannel(1024), history=True)
            wd.watch(nbr_live, on_neighbour)
            token = session.liveliness().declare_token(keys.alive_agent(i))
            ready = None
            try:
                yield DECLARED
                _wait_for_listeners(session, keys, me, listeners_of(scenario, i), startup_timeout, wd)
                ready = session.liveliness().declare_token(keys.ready_agent(i))
                yield READY
                deadline = time.monotonic() + startup_timeout
                perf = time.perf_counter
                cpu_start[0] = cpu.thread_split()
                while True:
                    t0 = perf()
                    if by_neighbours and k >= 0:
                        # tick k starts once every neighbour's message of tick k-1 is in
                        k += 1
                        if (k & 15) == 0 and (stop := _find_stop(grant_sub, cod)) is not None:
                            raise CoordinatorLost(f"{me}: the coordinator stopped the run at tick "
                                                  f"{stop.tick}: {stop.reason}")
                        deadline = time.monotonic() + wait_timeout
                        owed = neighbour_round(k, deadline)
                    else:
                        msg = wd.recv(grant_sub, keys.grant, deadline)
                        if msg is None:
                            raise LockstepTimeout(sender="coordinator", receiver=me, tick=k + 1,
                                                  waited=startup_timeout if k < 0 else wait_timeout,
                                                  what="grant")
                        t = type(msg)
                        if t is codec.Stop:
                            raise CoordinatorLost(f"{me}: the coordinator stopped the run at tick "
                                                  f"{msg.tick}: {msg.reason}")
                        if t is not codec.Grant:
                            reject("unexpected")
                            continue
                        if msg.tick != k + 1:
                            reject("replay" if msg.tick <= k else "tick")
                            continue
                        k = msg.tick
                        c["grants_received"] += 1
                        if crash_at is not None and k >= crash_at:
                            published[0] = True
                            if rec is not None:
                                rec.finish(agent, k)     # before the launcher's SIGKILL
                            return _crash(record(k), c, result_pub, grant_sub, wd)
                        deadline = time.monotonic() + wait_timeout
                        owed = msg.broadcasters
                    for j in owed:
                        r = row.get(j)
                        if r is None:
                            continue
                        sub = state_subs[j]
                        while pending[j] is None:
                            st = wd.recv(sub, keys.state(j), deadline, codec.MAX_STATE)
                            if st is None:
                                raise LockstepTimeout(sender=f"agent {j}", receiver=me, tick=k - 1,
                                                      waited=wait_timeout, what="state broadcast")
                            offer_state(j, st)
                        st, pending[j] = pending[j], None
                        if st.tick != k - 1:
                            raise TransportError(
                                f"{me}: agent {j}'s broadcast seq {st.seq} is of tick {st.tick}, "
                                f"owed for tick {k - 1}")
                        last_seq[j] = st.seq
                        if inbox is not None:       # the fault decision, at the receiving end
                            before = inbox.dropped
                            inbox.offer(j, st.seq, st.tick, st.vector())
                            if rec is not None:
                                rec.received(j, st.tick, st.position, inbox.dropped > before)
                        else:
                            if rec is not None:
                                rec.received(j, st.tick, st.position, False)
                            held[r, 0:3] = st.position
                            held[r, 3:6] = st.velocity
                        c["delivered_from"][j] += 1
                        c["delivered_bytes_from"][j] += codec.state_size(run_id, j, st.tick, st.seq)
                    if not by_neighbours:
                        for j, sub in state_subs.items():
                            if j not in owed:
                                drain(j, sub)
                    t1 = perf()
                    c["wait_s"] += t1 - t0
                    if k >= n_ticks:
                        break
                    if rec is not None:
                        rec.maybe_flush(agent, k)
                    triggered = bool(agent.step(k, held if inbox is None else inbox.held(k)))
                    t2 = perf()
                    if triggered:
                        if rec is not None:
                            rec.broadcast(k)
                        seq += 1
                        payload = cod.encode(codec.state_from_vector(run_id, i, k, seq, agent.broadcast()))
                        state_pub.put(payload)
                        c["state_sent"] += 1
                        c["state_bytes"] += len(payload)
                    if not by_neighbours:
                        ack_to = (ack_pub,)
                    else:       # the quiet note to the listeners; progress to the coordinator
                        ack_to = ((() if triggered else (state_pub,))
                                  + ((ack_pub,) if progress_due(k, n_ticks) else ()))
                    if ack_to:
                        payload = cod.encode(codec.Ack(run_id, i, k, triggered, seq))
                        for pub in ack_to:
                            pub.put(payload)
                        c["ack_sent"] += len(ack_to)
                        c["ack_bytes"] += len(payload) * len(ack_to)
                    c["compute_s"] += t2 - t1
                    c["send_s"] += perf() - t2
                    yield TICK
                if rec is not None:
                    rec.finish(agent, n_ticks)
                result = record()
                counters = result.counters
                published[0] = True
                result_pub.put(cod.encode(result))
                yield PUBLISHED
                while True:
                    try:
                        msg = wd.recv(grant_sub, keys.grant, time.monotonic() + max(wait_timeout, 30.0))
                    except CoordinatorLost:
                        # The coordinator's token may go before we read its Stop: look for it.
                        msg = _find_stop(grant_sub, cod)
                        if msg is None:
                            raise
                    if msg is None:
                        raise LockstepTimeout(sender="coordinator", receiver=me, tick=n_ticks,
                                              waited=max(wait_timeout, 30.0), what="stop")
                    if type(msg) is codec.Stop:
                        break
                    reject("replay" if type(msg) is codec.Grant else "unexpected")
                if not msg.ok:
                    raise CoordinatorLost(f"{me}: the run ended abnormally after the last tick: {msg!r}")
                counters["rejected"] = cod.counts()
                return counters
            except BaseException as exc:
                if not published[0]:
                    # A clean abort: hand over the record so far (the coordinator keeps it in
                    # the run directory as the partial record), then say why.
                    try:
                        result_pub.put(cod.encode(record()))
                        # keep the session open until the coordinator has collected (it drops
                        # its token when done): closing at once can lose a queued large put
                        linger = time.monotonic() + 3.0
                        while not coordinator_gone[0] and time.monotonic() < linger:
                            time.sleep(0.01)
                    except Exception:
                        pass
                if not isinstance(exc, CoordinatorLost):
                    try:
                        ack_pub.put(cod.encode(codec.Fault(run_id, i, max(k, 0), f"{type(exc).__name__}: {exc}")))
                    except Exception:
                        pass
                raise
            finally:
                if rec is not None:
                    rec.finish(agent, k)        # what an aborted run got to (no-op when done)
                if ready is not None:
                    ready.undeclare()
                token.undeclare()
                live.undeclare()
                nbr_live.undeclare()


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


def _find_stop(sub, cod):
    """A ``Stop`` already waiting in ``sub`` (foreign traffic skipped and counted), or None."""
    while (sample := sub.try_recv()) is not None:
        try:
            msg = cod.decode(sample.payload.to_bytes())
        except codec.Rejected as exc:
            cod.reject(exc.kind)
            continue
        if type(msg) is codec.Stop:
            return msg
    return None


def _fault_counters(c: dict, inbox) -> None:
    c["state_dropped"] = inbox.dropped
    c["state_delayed"] = inbox.delayed
    c["fault_events"] = inbox.flat_events()


def _crash(result, c: dict, result_pub, grant_sub, wd) -> dict:
    """Crash before tick k: publish the record so far, then wait to be killed (SIGKILL by the
    launcher), or for the coordinator's Stop when no launcher holds this process."""
    result_pub.put(wd.codec.encode(result))
    while True:
        if _find_stop(grant_sub, wd.codec) is not None:
            return result.counters
        wd.check()
        time.sleep(0.02)


def agent_main(spec: dict) -> None:
    """Target of a spawned agent process: ``spec`` holds ``run_agent``'s arguments."""
    if spec.pop("die_with_parent", False):
        die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher decides; it terminates us
    try:
        run_agent(spec.pop("scenario"), spec.pop("index"), **spec)
    except TransportError as exc:
        print(f"zenform agent: {exc}", file=sys.stderr)
        sys.exit(3)


def run_agent_group(scenario, agents: list[dict], **common) -> dict[int, dict]:
    """Scale mode: several followers in this process, each a full agent (its own Zenoh
    session, liveliness tokens, subscriptions, publishers and watchdog: its own participant
    on its own keys), all driven by this one thread, round-robin over their
    ``agent_phases``: every agent does its tick k before any does k + 1, as the lock-step
    asks, and no thread hand-off or GIL contention between them. ``agents``: one dict per
    follower with ``index`` and optionally ``connect``, ``listen``, ``recording``
    (overriding ``common``). Returns each agent's counters; if any agent raised, the
    others go on until they end (the coordinator stops them) and the first failure (a
    ``TransportError`` preferred) is raised."""
    out: dict[int, dict] = {}
    errors: list[tuple[int, BaseException]] = []
    running = {}
    for a in agents:
        kw = {**common, **{k: v for k, v in a.items() if k != "index"}}
        running[int(a["index"])] = agent_phases(scenario, int(a["index"]), **kw)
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
        for phases in running.values():      # interrupted: every agent's finally runs
            phases.close()
    if errors:
        errors.sort(key=lambda e: (not isinstance(e[1], TransportError), e[0]))
        raise errors[0][1]
    return out


def agent_group_main(spec: dict) -> None:
    """Target of a spawned scale-mode process: ``spec`` holds ``run_agent_group``'s arguments
    (``agents``: the per-follower part; the rest is shared)."""
    if spec.pop("die_with_parent", False):
        die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        run_agent_group(spec.pop("scenario"), spec.pop("agents"), **spec)
    except TransportError as exc:
        print(f"zenform agent: {exc}", file=sys.stderr)
        sys.exit(3)


def main(argv=None) -> None:
    """``python -m zenform.runtime.agent_process``: one agent against a running router."""
    ap = argparse.ArgumentParser(prog="python -m zenform.runtime.agent_process")
    ap.add_argument("--id", type=int, required=True)
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--connect", required=True, action="append")
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--factory", default=DEFAULT_FACTORY)
    ap.add_argument("--wait-timeout", type=float, default=10.0)
    ap.add_argument("--mode", choices=["client", "peer"], default="client")
    ap.add_argument("--listen", action="append")
    ap.add_argument("--secret-file", help="the run secret (hex, mode 0600); else $ZENFORM_SECRET")
    a = ap.parse_args(argv)
    from zenform.agents.scenario import load_scenario
    secret = codec.read_secret_file(a.secret_file) if a.secret_file else codec.secret_from_env()
    try:
        run_agent(load_scenario(a.scenario, a.set), a.id, run_id=a.run_id, connect=a.connect,
                  secret=secret, agent_factory=a.factory, wait_timeout=a.wait_timeout,
                  mode=a.mode, listen=a.listen)
    except TransportError as exc:
        print(f"zenform agent: {exc}", file=sys.stderr)
        sys.exit(3)


if __name__ == "__main__":
    main()
