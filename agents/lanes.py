"""The reference engine's ticks on lanes: one compiled loop over every (follower, axis) pair.

Within a tick the axes and the followers are independent, so each (follower, axis) pair is a
lane. Each quantity of the closed loop is a row of one buffer with a slot per lane, and a
substep is one loop over the lanes, which compiles to vector instructions. Every lane does
the operations of ``kernel.axis_rates`` in the same order, so a run is bit-identical to
``group_ticks`` and to ``FollowerAgent.step``. It covers the paper's case only (``applies``).
docs/numerics.md, "What keeping the bits took".
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from zenform.agents.control_law import leader_error, leader_rates, neighbour_error, neighbour_rates
from zenform.agents.jit import compiled, inlined
from zenform.agents.kernel import (
    AF,
    DELTA,
    DIVERGED,
    EXPLODED,
    OK,
    V,
    X,
    _euler,
    _table,
    _tick_times,
    closed_loop,
    end_group_tick,
)
from zenform.agents.params import EULER, VEC_ROWS, unpack
from zenform.agents.sign import ONE_THIRD, SGN, is_cube, is_cube_root

#: ``kernel.closed_loop`` inlined into the lane loop (a call cannot be vectorized)
_closed_loop = inlined(closed_loop)

#: slots per block; the rows of a block are this far apart
LANES = 64

# rows of a block: the state (kernel order), then what a substep reads and writes
S_X, S_V, S_DELTA, S_AF = 0, 1, 2, 3
E1, FF, D = 4, 5, 6                 # formation error (14), known rates of (13), disturbance draw
AUX = 7                             # 4 rows: u, W_hat, W, alpha (kernel.U ... kernel.ALPHA)
BAD = 11                            # 1.0 once the lane's state exploded
GAINS = 12                          # 12 rows: closed_loop's k (k1 ... k9, Gamma, drag, gravity)
B_I, DEGREE, TF, A_F, M, USE_Q = 24, 25, 26, 27, 28, 29
NBR = 30                            # per neighbour slot r, 4 rows from NBR + 4 r:
HELD_X, HELD_V, A_IJ, HAS = 0, 1, 2, 3   # held x_j^c, x_j'^c of the axis, a_ij, 1.0 if the slot is used
#: the state rows of a block and of the kernel's (4, 3) state buffer
_STATE_ROWS = ((S_X, X), (S_V, V), (S_DELTA, DELTA), (S_AF, AF))
#: rows of the index array: the lane's own offset column in the time table, its axis, then
#: per neighbour slot the neighbour's column
I_OWN, I_AXIS, I_NBR = 0, 1, 2

#: closed_loop's gains, as rows of AgentParams.vec
_GAIN_ROWS = tuple(VEC_ROWS.index(n) for n in ("k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8",
                                               "k9", "gamma", "drag", "gravity"))
_P, _Q = 4, 5                       # params.FLOAT_FIELDS positions of p and q
_SIGN_MODE, _INTEGRATOR, _ADAPTIVE = 1, 5, 6    # params.INT_FIELDS positions


def applies(fp: np.ndarray, ip: np.ndarray) -> bool:
    """Whether every follower (rows of the packed ``fp``, ``ip``) runs the case the lanes
    cover: Euler, fixed substeps, p = 1/3, q = 3, ``sgn``."""
    return bool(np.all(ip[:, _INTEGRATOR] == EULER) and not np.any(ip[:, _ADAPTIVE])
                and np.all(ip[:, _SIGN_MODE] == SGN)
                and all(is_cube_root(p) for p in fp[:, _P]) and all(is_cube(q) for q in fp[:, _Q]))


@register_jitable(inline='always')
def _gains(w, o, ln):
    """``closed_loop``'s ``k`` of lane ``ln`` of the block at ``o``."""
    return (w[o + GAINS * LANES + ln], w[o + (GAINS + 1) * LANES + ln], w[o + (GAINS + 2) * LANES + ln],
            w[o + (GAINS + 3) * LANES + ln], w[o + (GAINS + 4) * LANES + ln], w[o + (GAINS + 5) * LANES + ln],
            w[o + (GAINS + 6) * LANES + ln], w[o + (GAINS + 7) * LANES + ln], w[o + (GAINS + 8) * LANES + ln],
            w[o + (GAINS + 9) * LANES + ln], w[o + (GAINS + 10) * LANES + ln], w[o + (GAINS + 11) * LANES + ln])


@register_jitable(inline='always')
def _errors(w, o, idx, tv, n, kmax):
    """E1 and FF of ``n`` lanes at the evaluation time of ``tv`` (a row of the time table):
    the leader's terms, then each neighbour slot's, in ``formation_error``'s order."""
    if o < 0:               # never; tells the compiler no index below wraps around
        return
    for ln in range(n):
        c = idx[I_AXIS, ln]
        own = idx[I_OWN, ln]
        w[o + E1 * LANES + ln] = leader_error(w[o + S_X * LANES + ln], tv[own], tv[c], w[o + B_I * LANES + ln])
        w[o + FF * LANES + ln] = leader_rates(w[o + B_I * LANES + ln], tv[3 + c], w[o + DEGREE * LANES + ln],
                                             tv[own + 3])
    for r in range(kmax):
        base = (NBR + 4 * r) * LANES
        for ln in range(n):
            j = idx[I_NBR + r, ln]
            e = w[o + E1 * LANES + ln] + neighbour_error(w[o + S_X * LANES + ln], tv[idx[I_OWN, ln]],
                                                    w[o + base + A_IJ * LANES + ln], w[o + base + ln], tv[j])
            f = w[o + FF * LANES + ln] + neighbour_rates(w[o + base + A_IJ * LANES + ln],
                                                    w[o + base + HELD_V * LANES + ln], tv[j + 3])
            used = w[o + base + HAS * LANES + ln] > 0.0
            w[o + E1 * LANES + ln] = e if used else w[o + E1 * LANES + ln]
            w[o + FF * LANES + ln] = f if used else w[o + FF * LANES + ln]


@register_jitable(inline='always')
def _substep(w, o, h, n):
    """One Euler substep of ``n`` lanes: ``closed_loop`` (p = 1/3, q = 3, sgn) and the step."""
    if o < 0:               # never; tells the compiler no index below wraps around
        return
    for ln in range(n):
        x, v = w[o + S_X * LANES + ln], w[o + S_V * LANES + ln]
        de, af = w[o + S_DELTA * LANES + ln], w[o + S_AF * LANES + ln]
        vdot, ddot, af_dot, u, w_hat, dist, alpha = _closed_loop(
            w[o + E1 * LANES + ln], w[o + FF * LANES + ln], v, de, af, w[o + D * LANES + ln], _gains(w, o, ln),
            w[o + DEGREE * LANES + ln], w[o + TF * LANES + ln], w[o + A_F * LANES + ln], w[o + M * LANES + ln],
            ONE_THIRD, 3.0, w[o + USE_Q * LANES + ln], SGN, 1.0)
        w[o + AUX * LANES + ln] = u
        w[o + (AUX + 1) * LANES + ln] = w_hat
        w[o + (AUX + 2) * LANES + ln] = dist
        w[o + (AUX + 3) * LANES + ln] = alpha
        x, v, de, af = _euler(x, v, de, af, (v, vdot, ddot, af_dot), h)
        w[o + S_X * LANES + ln] = x
        w[o + S_V * LANES + ln] = v
        w[o + S_DELTA * LANES + ln] = de
        w[o + S_AF * LANES + ln] = af
        finite = (abs(x) < EXPLODED) & (abs(v) < EXPLODED) & (abs(de) < EXPLODED) & (abs(af) < EXPLODED)
        w[o + BAD * LANES + ln] = w[o + BAD * LANES + ln] if finite else 1.0


@register_jitable
def _slot(i, c, block):
    """Index in the flat lane buffer of row 0 of follower i's axis c (lane ``3 i + c``)."""
    blk, ln = divmod(3 * i + c, LANES)
    return blk * block + ln


@register_jitable
def _fill(fp, vec, glob, nbr, nbr_start, a, kmax):
    """The flat lane buffer (blocks of ``block = rows * LANES``) with the constant rows set,
    the index array (blocks, 2 + kmax, LANES), and ``block``. Follower i of ``fp`` is follower
    ``glob[i]`` of the swarm (its column of the broadcast table; the whole swarm:
    ``arange(N)``), its neighbours ``nbr`` are the swarm's."""
    N = fp.shape[0]
    n_blocks = (3 * N + LANES - 1) // LANES
    block = (NBR + 4 * kmax) * LANES
    w = np.zeros(n_blocks * block)
    idx = np.zeros((n_blocks, I_NBR + kmax, LANES), dtype=np.int64)
    for i in range(N):
        for c in range(3):
            p = _slot(i, c, block)
            blk, ln = divmod(3 * i + c, LANES)       # (p is blk * block + ln)
            for g in range(12):
                w[p + (GAINS + g) * LANES] = vec[i, _GAIN_ROWS[g], c]
            w[p + B_I * LANES] = fp[i, 0]           # params.FLOAT_FIELDS: b, degree, tf, a_f
            w[p + DEGREE * LANES] = fp[i, 1]
            w[p + TF * LANES] = fp[i, 2]
            w[p + A_F * LANES] = fp[i, 3]
            w[p + USE_Q * LANES] = fp[i, 6]
            w[p + M * LANES] = fp[i, 8]             # input_gain
            idx[blk, I_OWN, ln] = 6 + 6 * glob[i] + c
            idx[blk, I_AXIS, ln] = c
            for r in range(nbr_start[i + 1] - nbr_start[i]):
                base = p + (NBR + 4 * r) * LANES
                w[base + A_IJ * LANES] = a[nbr_start[i] + r]
                w[base + HAS * LANES] = 1.0
                idx[blk, I_NBR + r, ln] = 6 + 6 * nbr[nbr_start[i] + r] + c
    return w, idx, block


@compiled
def lane_ticks(fp, ip, vec, nbr, nbr_start, a, phases, offsets, k0, nk, states, bcast, noise,
               aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired, refine):
    """``kernel.group_ticks`` (same arguments, same results) on lanes; only where
    ``applies``."""
    N = states.shape[0]
    kmax = 0
    for i in range(N):
        kmax = max(kmax, nbr_start[i + 1] - nbr_start[i])
    P0 = unpack(fp[0], ip[0], vec[0], nbr[0:0], a[0:0], phases, offsets)
    w, idx, block = _fill(fp, vec, np.arange(N), nbr, nbr_start, a, kmax)
    for i in range(N):
        refine[i] = max(refine[i], 1)
    # the buffer goes in as an argument: built here, its loops did not vectorize
    return _ticks(w, idx, block, kmax, P0, nbr, nbr_start, k0, nk, states, bcast, noise,
                  aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired)


@register_jitable
def _ticks(w, idx, block, kmax, P0, nbr, nbr_start, k0, nk, states, bcast, noise,
           aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired):
    """``lane_ticks``'s loop over the ticks, on the lane buffer ``w`` (``_fill``)."""
    N = states.shape[0]
    table = _table(P0)
    h = P0.tick / P0.substeps
    went = np.zeros(N, dtype=np.bool_)
    slot = np.empty((N, 3), dtype=np.int64)     # row 0 of follower i's axis c in ``w``
    for i in range(N):
        for c in range(3):
            slot[i, c] = _slot(i, c, block)
    for kk in range(nk):
        k = k0 + kk
        _tick_times(P0, k, table, True)
        for i in range(N):
            for c in range(3):
                p = slot[i, c]
                for row, srow in _STATE_ROWS:
                    w[p + row * LANES] = states[i, srow, c]
                for r in range(nbr_start[i + 1] - nbr_start[i]):
                    j = nbr[nbr_start[i] + r]
                    base = p + (NBR + 4 * r) * LANES
                    w[base + HELD_X * LANES] = bcast[j, c]
                    w[base + HELD_V * LANES] = bcast[j, 3 + c]
        for s in range(P0.substeps):
            for i in range(N):
                for c in range(3):
                    w[slot[i, c] + D * LANES] = noise[i, kk, s, c]
            for blk in range(idx.shape[0]):
                n = min(LANES, 3 * N - blk * LANES)
                _errors(w, blk * block, idx[blk], table[s], n, kmax)
                _substep(w, blk * block, h, n)
            if s == 0:
                _read_aux(w, aux_first, slot)
        _read_aux(w, aux_last, slot)
        for i in range(N):
            for c in range(3):
                for row, srow in _STATE_ROWS:
                    states[i, srow, c] = w[slot[i, c] + row * LANES]
        for i in range(N):                 # the first in follower order, as group_ticks stops
            for c in range(3):
                if w[slot[i, c] + BAD * LANES] > 0.0:
                    return DIVERGED, i, k
        end_group_tick(k, states, aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired,
                       went, bcast)
    return OK, -1, -1


@register_jitable
def _read_aux(w, out, slot):
    """The AUX rows into ``out`` (N, 4, 3); ``slot`` (N, 3) as in ``_ticks``."""
    for i in range(slot.shape[0]):
        for c in range(3):
            for q in range(4):
                out[i, q, c] = w[slot[i, c] + (AUX + q) * LANES]
