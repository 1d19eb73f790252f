"""The in-process reference engine (``zenform sim``): every follower in one process, one agent code.

Any law that keeps the agent contract runs here, stepped one tick at a time through
``step``, with the delivery rule of every engine (``runtime/network/delivery.py``). The
paper's law runs its ticks in compiled calls instead: ``lanes.lane_ticks`` for the paper's
exponents, else ``kernel.group_ticks``, with the operations of ``FollowerAgent.step``. A
scenario with faults or a Section 6 extension runs stepwise, through the fault buffer of
each receiver, as a distributed agent does. docs/numerics.md.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import NoReturn

import numpy as np

from zenform.agents import jit, kernel, lanes
from zenform.agents.agent import NOISE_CHUNK, FollowerAgent
from zenform.agents.contract import LawInfo, checked_agent_class
from zenform.agents.errors import DivergenceError
from zenform.agents.scenario import Scenario
from zenform.runtime.engine.factory import held_rows
from zenform.runtime.errors import LawError
from zenform.runtime.network import faults
from zenform.runtime.network.delivery import held_from
from zenform.runtime.results.failure import law_error
from zenform.runtime.results.result import SimResult
from zenform.runtime.results.rundir import PartialRecord

#: progress(ticks_done, n_ticks, broadcasts_so_far) is called about this often (s)
PROGRESS_PERIOD = 0.5
#: bytes of one half of the grouped engine's double-buffered disturbance draws: a chunk of
#: ticks holds at most ``NOISE_CHUNK`` ticks and at most this much (N x ticks x substeps x 3)
NOISE_BYTES = 64 * 2**20


def build_agents(scenario: Scenario, *, compiled: bool = True) -> list:
    """Every follower of the scenario's law (its ``[agent]`` class, else ``FollowerAgent``);
    a plug-in class is checked against the contract first (``AgentContractError``), and a
    constructor that raises is a ``LawError`` before tick 0."""
    cls = checked_agent_class(scenario)
    if cls is FollowerAgent:
        return [FollowerAgent(scenario, i, compiled=compiled) for i in range(scenario.n_followers)]
    agents: list = []
    try:
        for i in range(scenario.n_followers):
            agents.append(cls(scenario, i))
    except Exception as exc:
        failed = law_error(exc, len(agents), None)
        if failed is None:
            raise
        raise failed from exc
    return agents


def run_reference(scenario: Scenario, *, compiled: bool = True,
                  progress: Callable[[int, int, int], None] | None = None,
                  status: Callable[[str], None] | None = None) -> SimResult:
    """Simulate the scenario in-process and return the result (raises DivergenceError;
    AgentContractError for a plug-in law that breaks the contract). ``status`` is told
    "compiling the kernel (once)" when the compiled engine's kernel is not in the cache yet."""
    agents = build_agents(scenario, compiled=compiled)
    paper = all(isinstance(a, FollowerAgent) for a in agents)
    events = held = None
    if not scenario.plain:
        events, held, ticks = _run_faulted(scenario, agents, progress)
    elif compiled and paper:
        _run_grouped(scenario, agents, progress, status)
        ticks = [a.trigger_ticks for a in agents]
    else:
        ticks = _run_stepwise(scenario, agents, progress)
    info: dict = {}
    refine = [getattr(a, "max_refine_seen", None) for a in agents]
    known = [r for r in refine if r is not None]
    if refine and len(known) == len(refine):
        info["max_refine"] = int(max(known))
    if events is not None:
        info["faults"] = faults.summary(events, scenario)
    result = SimResult.from_histories(scenario, [a.history() for a in agents], ticks, info=info)
    if events is not None:
        result.fault_events = events
        result.held_at_end = held       # per follower, the (K, B) broadcasts it held last
    return result


def _report(progress, k: int, n_ticks: int, sent: int, t_last: float) -> float:
    """Call ``progress`` about every PROGRESS_PERIOD s and at the end; the new t_last."""
    if progress is not None and (time.perf_counter() - t_last > PROGRESS_PERIOD or k == n_ticks):
        progress(k, n_ticks, sent)
        return time.perf_counter()
    return t_last


def _run_faulted(scenario, agents, progress):
    """Stepwise, every receiver through its ``DelayLine``; returns the fault events, what each
    follower held at the end (raw broadcasts, before the predictor) and the trigger ticks."""
    n, n_ticks = len(agents), scenario.n_ticks
    nbrs = [scenario.neighbours(i) for i in range(n)]
    init = {i: np.asarray(a.initial_broadcast(), dtype=float) for i, a in enumerate(agents)}
    law = LawInfo.of(agents[0]) if agents else LawInfo(0)
    inboxes = [faults.DelayLine(scenario, i, nbrs[i], held_rows(nbrs[i], init, law.broadcast_length),
                                predictor=law.supports_predictor) for i in range(n)]
    listeners = [[i for i in range(n) if j in inboxes[i].row] for j in range(n)]
    crash = faults.crash_ticks(scenario)
    seq = [0] * n
    ticks: list[list[int]] = [[] for _ in range(n)]
    sent = 0
    t_last = time.perf_counter()
    i = k = 0
    try:
        for k in range(n_ticks):
            fired = []
            for i, a in enumerate(agents):
                if faults.alive(crash, i, k) and a.step(k, inboxes[i].held(k)):
                    fired.append(i)
            for j in fired:                   # offered for tick k+1, after every agent stepped
                seq[j] += 1
                ticks[j].append(k)
                i = j
                vec = np.asarray(agents[j].broadcast(), dtype=float)
                for r in listeners[j]:
                    if faults.receives(crash, r, k):
                        inboxes[r].offer(j, seq[j], k, vec)
            sent += len(fired)
            t_last = _report(progress, k + 1, n_ticks, sent, t_last)
    except Exception as exc:
        raise_law_failed(exc, agents, ticks, i, k)
    events = faults.crash_events(scenario)
    for box in inboxes:
        box.finish()
        events.extend(box.events)
    return faults.event_array(events), [box.raw.copy() for box in inboxes], ticks


def _run_stepwise(scenario, agents, progress) -> list[list[int]]:
    """One tick at a time through ``step``; returns each follower's trigger ticks."""
    n, n_ticks = len(agents), scenario.n_ticks
    held = np.array([np.asarray(a.initial_broadcast(), dtype=float) for a in agents])  # (N, B) last broadcasts
    rows = [np.array(scenario.neighbours(i), dtype=np.int64) for i in range(n)]
    ticks: list[list[int]] = [[] for _ in range(n)]
    sent = 0
    t_last = time.perf_counter()
    arriving: dict[int, list] = {}        # tick -> broadcasts held from it on
    i = k = 0
    try:
        for k in range(n_ticks):
            for j, vec in arriving.pop(k, ()):
                held[j] = vec
            fired = []
            for i, a in enumerate(agents):
                if a.step(k, held[rows[i]]):
                    fired.append(i)
            for i in fired:                   # read after every agent stepped, held from tick k+1
                arriving.setdefault(held_from(k), []).append((i, agents[i].broadcast()))
                ticks[i].append(k)
            sent += len(fired)
            t_last = _report(progress, k + 1, n_ticks, sent, t_last)
    except Exception as exc:
        raise_law_failed(exc, agents, ticks, i, k)
    return ticks


def law_failed(exc: BaseException, agents: list, ticks: list[list[int]], i: int, k: int) -> LawError | None:
    """``exc``, raised by follower ``i``'s law in tick ``k``, as a ``LawError`` holding the
    record so far: the followers before ``i`` got to row k + 1, the others to row k (none if
    a law's ``history()`` raises too). None: ``exc`` is not the law's (``failure.law_error``)
    or is a ``DivergenceError``, which keeps its own exit."""
    if isinstance(exc, DivergenceError):
        return None
    try:
        record = PartialRecord(histories={j: a.history() for j, a in enumerate(agents)},
                               trigger_ticks={j: list(t) for j, t in enumerate(ticks)},
                               last_tick={j: k + 1 if j < i else k for j in range(len(agents))})
    except Exception:  # noqa: BLE001 - a law broken beyond its step: the error without the record
        record = None
    return law_error(exc, i, k, record)


def raise_law_failed(exc: Exception, agents: list, ticks: list[list[int]], i: int, k: int) -> NoReturn:
    """Raise ``exc`` as ``law_failed`` gives it (the record so far), or itself when it is not
    the law's."""
    failed = law_failed(exc, agents, ticks, i, k)
    if failed is None:
        raise exc
    raise failed from exc


def _run_grouped(scenario, agents, progress, status=None) -> None:
    """All agents' ticks in ``lanes.lane_ticks`` (where it applies) or ``kernel.group_ticks``,
    one compiled call per chunk of ``noise_chunk`` ticks, on the agents' own buffers
    (``FollowerAgent.kernel_buffers``), which end as ``step`` would have left them. The kernel
    releases the GIL: the next chunk's disturbance is drawn on a second thread while it runs
    (double-buffered; the same values as drawing tick by tick)."""
    from concurrent.futures import ThreadPoolExecutor

    n = len(agents)
    n_ticks = scenario.n_ticks
    bcast = np.array([a.initial_broadcast() for a in agents])     # (N, 6) last broadcasts
    bufs = [a.kernel_buffers() for a in agents]      # the agents' own arrays, not copies
    packed = [b.packed for b in bufs]
    fp, ip, vec = (np.stack([p[j] for p in packed]) for j in range(3))
    ticks = lanes.lane_ticks if lanes.applies(fp, ip) else kernel.group_ticks
    warm = jit.warm_marker(ticks.__name__, sys.modules[ticks.__module__].__file__)
    if status is not None and not warm.exists():      # before start(): it compiles too
        status("compiling the kernel (once)")
    for a in agents:
        a.start(bcast[np.asarray(a.neighbours, dtype=np.int64)])
    nbr = np.concatenate([p[3] for p in packed]).astype(np.int64)
    wts = np.concatenate([p[4] for p in packed]).astype(float)
    nbr_start = np.concatenate([[0], np.cumsum([len(p[3]) for p in packed])]).astype(np.int64)
    phases, offsets = packed[0][5], packed[0][6]
    states, last, rec, aux_first, aux_last = (
        np.stack([getattr(b, name) for b in bufs]) for name in ("state", "last", "record", "aux_first", "aux_last"))
    refine = np.array([a.max_refine_seen for a in agents], dtype=np.int64)
    eps_x, eps_v = agents[0].thresholds
    chunk = noise_chunk(n, scenario.time.substeps, n_ticks)
    noise = [np.empty((n, chunk, scenario.time.substeps, 3)) for _ in range(2 if n_ticks > chunk else 1)]

    def draw(out: np.ndarray) -> np.ndarray:
        for i, a in enumerate(agents):
            a.disturbance.fill(out[i])
        return out

    sent = 0
    t_last = time.perf_counter()
    with ThreadPoolExecutor(1, thread_name_prefix="zenform-noise") as pool:
        ahead = pool.submit(draw, noise[0])
        for c, k0 in enumerate(range(0, n_ticks, chunk)):
            this = ahead.result()
            if k0 + chunk < n_ticks:
                ahead = pool.submit(draw, noise[(c + 1) % 2])
            nk = min(chunk, n_ticks - k0)
            fired = np.empty((n, nk), dtype=np.int64)
            n_fired = np.zeros(n, dtype=np.int64)
            status, who, k_bad = ticks(
                fp, ip, vec, nbr, nbr_start, wts, phases, offsets, k0, nk, states, bcast, this,
                aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired, refine)
            for i, a in enumerate(agents):
                a.add_triggers(fired[i, :n_fired[i]], refine[i])
            if status != kernel.OK:
                ahead.cancel()
                a = agents[who]
                detail = ("non-finite or exploding state" if status == kernel.DIVERGED else
                          f"needs {refine[who]} sub-substeps, above time.max_refine = {a.params.max_refine}")
                raise DivergenceError(who, int(k_bad), k_bad * a.params.tick, detail)
            sent += int(n_fired.sum())
            t_last = _report(progress, k0 + nk, n_ticks, sent, t_last)
    _mark(warm)
    for i, b in enumerate(bufs):
        b.state[:] = states[i]
        b.last[:] = last[i]
        b.record[:] = rec[i]
        b.aux_first[:] = aux_first[i]
        b.aux_last[:] = aux_last[i]


def noise_chunk(n: int, substeps: int, n_ticks: int) -> int:
    """Ticks per compiled call of the grouped engine: ``NOISE_CHUNK``, fewer for a shorter
    run or where ``n`` followers' draws of that many ticks would pass ``NOISE_BYTES``."""
    per_tick = max(1, int(n) * int(substeps) * 3 * 8)
    return max(1, min(NOISE_CHUNK, int(n_ticks), NOISE_BYTES // per_tick))


def _mark(marker) -> None:
    """Leave the kernel's warm marker (a read-only cache: none, and the line shows again)."""
    try:
        marker.touch()
    except OSError:
        pass
