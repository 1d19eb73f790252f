"""One tick of a group of the paper's followers in one compiled call, each with its own held rows.

A process hosting several followers (the distributed runtime's scale mode) steps them as
one group: ``LaneGroup.step(k, helds)`` gives the same states, records and trigger decisions
as each follower's ``FollowerAgent.step(k, held)``, bit for bit, on the lanes of
``agents/lanes.py`` (every (follower, axis) pair a lane, the same operations in the same
order). Unlike ``lanes.lane_ticks``, which reads every neighbour's broadcast from one table
of the whole swarm, each follower here brings the rows it holds (its own view of its
neighbours, faults included), and the group is any subset of the swarm. The group's
followers keep their own objects: their state, record and last-broadcast arrays become
views into the group's stacked arrays, so ``history()``, ``broadcast()`` and a lone
``step`` see what the group wrote. ``group_for`` says whether a group applies: the paper's
law compiled, its own trigger (11), no forced broadcasts, one threshold pair, the lanes'
case (``lanes.applies``); ``group_stepper`` picks that or a plug-in law's group hook
(``contract.GROUP_HOOK``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba.extending import register_jitable

from zenform.agents import lanes
from zenform.agents.agent import STEP_NOISE_CHUNK, FollowerAgent
from zenform.agents.contract import GROUP_HOOK
from zenform.agents.errors import DivergenceError
from zenform.agents.jit import compiled, warm_marker
from zenform.agents.kernel import DIVERGED, OK, _table, _tick_times, end_group_tick
from zenform.agents.lanes import (
    BAD,
    HELD_V,
    HELD_X,
    I_NBR,
    LANES,
    NBR,
    S_AF,
    S_DELTA,
    S_V,
    S_X,
    D,
)
from zenform.agents.lanes import _fill as fill_lanes
from zenform.agents.params import unpack

#: ticks of disturbance a group draws for each of its agents at a time (``LaneGroup._draw``):
#: as many as an agent stepping alone, so the chunks cost no more memory than theirs
NOISE_CHUNK = STEP_NOISE_CHUNK
_STATE_ROWS = ((S_X, 0), (S_V, 1), (S_DELTA, 2), (S_AF, 3))    # lane rows, kernel's X, V, DELTA, AF


@compiled
def group_lanes(fp, vec, glob, nbr, nbr_start, a):
    """The group's lane buffer, index array and block size (``lanes._fill``)."""
    kmax = 0
    for i in range(fp.shape[0]):
        kmax = max(kmax, nbr_start[i + 1] - nbr_start[i])
    return fill_lanes(fp, vec, glob, nbr, nbr_start, a, kmax)


@compiled
def group_tick(fp, ip, vec, phases, offsets, w, idx, block, nbr_start, who, k, states, held, noise,
               aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired, went, bcast):
    """Tick k of the group on its lanes (``group_lanes``): follower i holds the rows
    ``held[nbr_start[i]:nbr_start[i+1]]`` and draws ``noise[i]`` (substeps, 3); states,
    records and triggers as ``lanes.lane_ticks`` leaves them (``went[i]``: follower i
    broadcasts). The formation's functions of time are evaluated for the group's first
    follower and ``who`` only (the rest of the group and every neighbour: ``group_needs``),
    not the whole swarm. Returns (status, the first failing follower or -1)."""
    N = states.shape[0]
    kmax = idx.shape[1] - I_NBR
    # P0 as the first follower with ``who`` for neighbours: ``_time_values`` fills their columns
    P0 = unpack(fp[0], ip[0], vec[0], who, np.zeros(who.shape[0]), phases, offsets)
    table = _table(P0)
    h = P0.tick / P0.substeps
    _tick_times(P0, k, table, False)
    for i in range(N):
        for c in range(3):
            blk, ln = divmod(3 * i + c, LANES)
            p = blk * block + ln
            for row, srow in _STATE_ROWS:
                w[p + row * LANES] = states[i, srow, c]
            for r in range(nbr_start[i + 1] - nbr_start[i]):
                base = p + (NBR + 4 * r) * LANES
                w[base + HELD_X * LANES] = held[nbr_start[i] + r, c]
                w[base + HELD_V * LANES] = held[nbr_start[i] + r, 3 + c]
    for s in range(P0.substeps):
        for i in range(N):
            for c in range(3):
                blk, ln = divmod(3 * i + c, LANES)
                w[blk * block + ln + D * LANES] = noise[i, s, c]
        for b in range(idx.shape[0]):
            n = min(LANES, 3 * N - b * LANES)
            lanes._errors(w, b * block, idx[b], table[s], n, kmax)
            lanes._substep(w, b * block, h, n)
        if s == 0:
            _aux(w, block, aux_first)
    _aux(w, block, aux_last)
    for i in range(N):
        for c in range(3):
            blk, ln = divmod(3 * i + c, LANES)
            for row, srow in _STATE_ROWS:
                states[i, srow, c] = w[blk * block + ln + row * LANES]
    for i in range(N):
        for c in range(3):
            blk, ln = divmod(3 * i + c, LANES)
            if w[blk * block + ln + BAD * LANES] > 0.0:
                return DIVERGED, i
    n_fired[:] = 0
    end_group_tick(k, states, aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired, went, bcast)
    return OK, -1


def group_needs(index: np.ndarray, nbr: np.ndarray) -> np.ndarray:
    """The followers whose formation offsets a group's tick reads, but ``index[0]``: the
    group's own (``index``) and their neighbours (``nbr``), each once."""
    need = np.unique(np.concatenate([index, nbr]).astype(np.int64))
    return need[need != index[0]]


@register_jitable
def _aux(w, block, out):
    """The AUX rows of every lane into ``out`` (N, 4, 3)."""
    for i in range(out.shape[0]):
        for c in range(3):
            blk, ln = divmod(3 * i + c, LANES)
            for q in range(4):
                out[i, q, c] = w[blk * block + ln + (lanes.AUX + q) * LANES]


def _eligible(agent) -> bool:
    """The paper's law, compiled, deciding with its own trigger (11) and nothing forced."""
    return (type(agent) is FollowerAgent and agent._packed is not None and agent._trigger is None
            and not agent._forcing)


def group_stepper(agents: list) -> Callable[[int, list], list[bool]] | None:
    """What steps ``agents`` (two or more followers) as one group, ``stepper(k, helds)`` ->
    whether each broadcasts: the paper's law on lanes (``group_for``), or a plug-in law's
    group hook (``contract.GROUP_HOOK``) when every agent is of one class that has it;
    None: each agent ``step``s alone."""
    if len(agents) < 2:
        return None
    cls = type(agents[0])
    hook = getattr(cls, GROUP_HOOK, None)
    if hook is not None and all(type(a) is cls for a in agents):
        return lambda k, helds: [bool(f) for f in hook(agents, k, helds)]
    group = group_for(agents)
    return None if group is None else group.step


def group_for(agents: list) -> LaneGroup | None:
    """A ``LaneGroup`` of ``agents`` (two or more), or None where one does not apply."""
    if len(agents) < 2 or not all(_eligible(a) for a in agents):
        return None
    if len({tuple(a._kernel_eps) for a in agents}) != 1:
        return None
    fp, ip = (np.stack([a._packed[j] for a in agents]) for j in range(2))
    return LaneGroup(agents) if lanes.applies(fp, ip) else None


class LaneGroup:
    """The followers ``agents`` (``FollowerAgent``, ``group_for``), stepped one tick at a time."""

    def __init__(self, agents: list):
        self.agents = list(agents)
        packed = [a._packed for a in agents]
        self.fp, self.ip, self.vec = (np.ascontiguousarray(np.stack([p[j] for p in packed])) for j in range(3))
        self.phases, self.offsets = packed[0][5], packed[0][6]
        nbr = np.concatenate([p[3] for p in packed]).astype(np.int64)
        wts = np.concatenate([p[4] for p in packed]).astype(float)
        self.nbr_start = np.concatenate([[0], np.cumsum([len(p[3]) for p in packed])]).astype(np.int64)
        glob = np.array([a.index for a in agents], dtype=np.int64)
        self.w, self.idx, self.block = group_lanes(self.fp, self.vec, glob, nbr, self.nbr_start, wts)
        self.who = group_needs(glob, nbr)
        self.eps_x, self.eps_v = agents[0]._kernel_eps
        self._adopt()
        n = len(agents)
        self.fired = np.empty((n, 1), dtype=np.int64)
        self.n_fired = np.zeros(n, dtype=np.int64)
        self.went = np.zeros(n, dtype=np.bool_)
        self.bcast = np.empty((n, 6))
        self.noise = np.empty((n, agents[0].disturbance.substeps, 3))
        self.noise_chunk = np.empty((n, NOISE_CHUNK, agents[0].disturbance.substeps, 3))
        self.noise_rows = list(self.noise_chunk)    # each agent's chunk of draws, once adopted
        self.noise_start = -1                       # the tick of the chunk's first row
        self.n_held = int(self.nbr_start[-1])
        self.started = False

    def _adopt(self) -> None:
        """Stack the agents' kernel arrays (``FollowerAgent.kernel_buffers``) and make each
        agent's own arrays views into the stacks."""
        bufs = [a.kernel_buffers() for a in self.agents]
        self.states, self.last, self.rec, self.aux_first, self.aux_last = (
            np.stack([getattr(b, name) for b in bufs]) for name in ("state", "last", "record", "aux_first", "aux_last"))
        for i, a in enumerate(self.agents):
            a.state.buffer = self.states[i]
            a._last, a._rec_buf = self.last[i], self.rec[i]
            a._aux_first, a._aux_last = self.aux_first[i], self.aux_last[i]
            a._rec = {name: a._rec_buf[r] for r, name in enumerate(a._rec)}

    def _draw(self, k: int) -> None:
        """Tick k's disturbance of every agent into ``noise``. The group draws
        ``NOISE_CHUNK`` ticks at a time into the agents' own chunks (``Disturbance.fill``,
        each from its own generator, in order: the same values), adopted as views into its
        stack, and copies one tick of them per step; once an agent has drawn on its own
        (stepped alone past the chunk), each agent's own chunk is read instead."""
        agents, rows = self.agents, self.noise_rows
        j = k - self.noise_start
        if not (0 <= j < NOISE_CHUNK and all(a._noise is row for a, row in zip(agents, rows, strict=True))):
            if not all(a.disturbance.drawn == k for a in agents):
                for i, a in enumerate(agents):
                    self.noise[i] = a._noise_for(k)
                return
            for a, row in zip(agents, rows, strict=True):
                a.disturbance.fill(row)
                a._noise, a._noise_start = row, k
            self.noise_start, j = k, 0
        np.copyto(self.noise, self.noise_chunk[:, j])

    def step(self, k: int, helds: list[np.ndarray]) -> list[bool]:
        """Tick k of every agent, follower i integrating with ``helds[i]`` (K_i, 6); whether
        each broadcasts (its trigger tick recorded as ``step`` records it). Raises
        ``DivergenceError`` for the first follower that diverged."""
        if not self.started:            # alpha_f(0) = alpha(0), as each agent's first ``step``
            for a, h in zip(self.agents, helds, strict=True):
                a.start(np.ascontiguousarray(h, dtype=float).reshape(len(a.neighbours), 6))
            self.started = True
        self._draw(k)
        held = np.concatenate(helds, dtype=float) if helds else np.empty((0, 6))
        if held.shape != (self.n_held, 6):
            raise ValueError(f"the group holds {self.n_held} rows of 6, not {held.shape}")
        status, failed = group_tick(self.fp, self.ip, self.vec, self.phases, self.offsets, self.w, self.idx,
                                 self.block, self.nbr_start, self.who, k, self.states, held, self.noise, self.aux_first,
                                 self.aux_last, self.rec, self.last, self.eps_x, self.eps_v, self.fired,
                                 self.n_fired, self.went, self.bcast)
        if status != OK:
            a = self.agents[failed]
            raise DivergenceError(a.index, k, k * a.params.tick, "non-finite or exploding state")
        out = self.went.tolist()
        for a, went in zip(self.agents, out, strict=True):
            if went:
                a.trigger_ticks.append(k)
        return out


def warm(scenario) -> None:
    """Compile ``group_tick`` into the kernel cache (once: its ``jit.warm_marker``), so that
    the processes that step groups of ``scenario``'s followers load it instead."""
    marker = warm_marker("group_tick", __file__)
    if marker.exists() or scenario.n_followers < 2:
        return
    agents = [FollowerAgent(scenario, i) for i in range(2)]
    group = group_for(agents)
    if group is None:
        return
    try:
        group.step(0, [np.zeros((len(a.neighbours), 6)) for a in agents])
    except DivergenceError:
        pass                        # (zeros held: the values do not matter, the compiled code does)
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.touch()
