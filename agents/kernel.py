"""One follower's tick: the compiled kernel and its numpy reference, eqs. (1), (4)-(5), (13), (15), (18).

The follower integrates its own closed loop over ``substeps`` local steps, with its
neighbours' last broadcasts held and one disturbance draw per substep. With ``adaptive``
each substep takes as many steps as the state's stiffness asks for (``stiffness``, at most
``max_refine``). ``agent_tick`` (numba, one axis at a time) and ``agent_tick_numpy`` (numpy
on (3,) vectors) call the same functions of agents/ and are tested equal.
docs/numerics.md.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba.core import types as nbtypes
from numba.extending import intrinsic, register_jitable

from zenform.agents.control_law import control_law, feedforward, formation_error, virtual_control
from zenform.agents.dynamics import acceleration, lumped_disturbance
from zenform.agents.filter import filter_rate
from zenform.agents.formation import formation_offset
from zenform.agents.jit import compiled
from zenform.agents.leader import leader_state
from zenform.agents.observer import observer_estimate, observer_rate
from zenform.agents.params import (
    DRAG,
    EULER,
    GAMMA,
    GRAVITY,
    K1,
    K2,
    K3,
    K4,
    K5,
    K6,
    K7,
    K8,
    K9,
    LEADER_ORIGIN,
    LEADER_VELOCITY,
    AgentParams,
    unpack,
)

#: status codes of agent_tick
OK = 0
DIVERGED = 1
TOO_STIFF = 2

#: beyond this magnitude a state component counts as exploding
EXPLODED = 1e12


# state rows of the (4, 3) buffer; AgentState in agent.py names them
X, V, DELTA, AF = 0, 1, 2, 3
# aux rows returned by a rates evaluation
U, W_HAT, W, ALPHA = 0, 1, 2, 3
#: rows of the (5, n_ticks + 1, 3) record buffer (FollowerAgent.history)
RECORD_ROWS = ("x", "v", "u", "w_hat", "w")


# ----------------------------------------------------------------------------- scalar helpers

@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (llvm.fma)."""
    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)
    return nbtypes.float64(nbtypes.float64, nbtypes.float64, nbtypes.float64), codegen


@register_jitable
def _norm3(d0, d1, d2):
    """``np.linalg.norm`` of a (3,)-vector as numpy computes it here: ``sqrt`` of the
    BLAS dot ``fma(d2, d2, fma(d1, d1, d0 * d0))``."""
    return np.sqrt(_fma(d2, d2, _fma(d1, d1, d0 * d0)))


@register_jitable
def _should_trigger(state, last, eps_x, eps_v):
    """Eq. (11), ``trigger.should_trigger`` on the state rows x, v and the last broadcast
    ``last`` (6,) (numba has no ``np.linalg.norm`` without scipy; the regression test
    checks the two agree)."""
    nx = _norm3(state[X, 0] - last[0], state[X, 1] - last[1], state[X, 2] - last[2])
    nv = _norm3(state[V, 0] - last[3], state[V, 1] - last[4], state[V, 2] - last[5])
    return nx >= eps_x or nv >= eps_v


# ----------------------------------------------------------------------------- one tick

@register_jitable
def _time_values(P, t, tv, everyone):
    """The known functions of time at t into ``tv`` (6 + 6N,): the leader's state (2), then
    each follower j's formation offset and rate at ``6 + 6j``. Only the agent's own and its
    neighbours' unless ``everyone`` (a group of agents shares one evaluation)."""
    x0 = leader_state(P.leader_code, P.leader_r, P.leader_omega, P.leader_vz,
                      P.vec[LEADER_ORIGIN], P.vec[LEADER_VELOCITY], t)
    for c in range(6):
        tv[c] = x0[c]
    n = P.phases.shape[0]
    K = P.nbr.shape[0]
    for r in range(n if everyone else K + 1):
        j = r if everyone else (P.index if r == K else P.nbr[r])
        o = formation_offset(P.shape_code, P.radius, P.shape_omega, P.phases, P.offsets, j, t)
        for c in range(6):
            tv[6 + 6 * j + c] = o[c]


@register_jitable
def _tick_times(P, k, table, everyone):
    """``_time_values`` at every evaluation time of tick k with fixed substeps: row s is
    t_s = k tick + s h (Euler); rows 3s, 3s+1, 3s+2 are t_s, t_s + h/2, t_s + h (RK4)."""
    h = P.tick / P.substeps
    t_tick = k * P.tick
    for s in range(P.substeps):
        t = t_tick + s * h
        if P.integrator == EULER:
            _time_values(P, t, table[s], everyone)
        else:
            _time_values(P, t, table[3 * s], everyone)
            _time_values(P, t + 0.5 * h, table[3 * s + 1], everyone)
            _time_values(P, t + h, table[3 * s + 2], everyone)


@register_jitable
def closed_loop(e1, ff, v, delta, af, d, k, degree, tf, a_f, m, p, q, use_q, mode, width):
    """The loop's rates on one axis once the formation error ``e1`` (14) and the known rates
    ``ff`` of (13) are summed over the neighbours: ``k`` is that axis's (k1, ..., k9,
    Gamma, drag C, gravity g). Returns ``(v', delta', alpha_f', u, W_hat, W, alpha)``.
    ``axis_rates`` and the lane kernel (agents/lanes.py) both end here."""
    k1, k2, k3, k4, k5, k6, k7, k8, k9, gamma, drag, gravity = k
    alpha = virtual_control(e1, ff, degree, k4, k5, k6, gamma, p, q, use_q, mode, width)   # (13)
    af_dot = filter_rate(af, alpha, tf, a_f, p, q, use_q, mode, width)                    # (15)
    e2 = v - af                                                                           # (16)
    w_hat = observer_estimate(v - delta, k1, k2, k3, p, q, mode, width)                   # (5)
    u = control_law(e2, w_hat, af_dot, k7, k8, k9, p, q, use_q, m)                        # (18)
    w = lumped_disturbance(v, gravity, drag, d)                                           # (3)
    # (1) with P = I, Q = 0; (4)
    return acceleration(w, m, u), observer_rate(w_hat, m, u), af_dot, u, w_hat, w, alpha


@register_jitable(inline='always')
def axis_gains(g, c):
    """``closed_loop``'s ``k`` of axis ``c`` from ``AgentParams.vec``."""
    return (g[K1, c], g[K2, c], g[K3, c], g[K4, c], g[K5, c], g[K6, c], g[K7, c], g[K8, c],
            g[K9, c], g[GAMMA, c], g[DRAG, c], g[GRAVITY, c])


@register_jitable(inline='always')
def axis_rates(P, tv, c, x, v, delta, af, held, d, s_j, sd_j):
    """Right-hand side of the agent's closed loop on axis ``c`` (every law of Section 5 is
    diagonal, so the axes are independent within a tick).

    ``tv`` holds the leader and formation values at the evaluation time (``_time_values``);
    ``held`` (K, 6) the neighbours' last broadcasts, ``d`` the disturbance draw; ``s_j``,
    ``sd_j`` (K,) are scratch. Returns ``(x', v', delta', alpha_f', u, W_hat, W, alpha,
    E)``, E the formation error (14)."""
    for r in range(P.nbr.shape[0]):
        base = 6 + 6 * P.nbr[r]
        s_j[r] = tv[base + c]
        sd_j[r] = tv[base + 3 + c]
    own = 6 + 6 * P.index
    e1 = formation_error(x, tv[own + c], tv[c], P.b, P.a, held[:, c], s_j)                # (14)
    ff = feedforward(P.a, held[:, 3 + c], sd_j, P.b, tv[3 + c], P.degree, tv[own + 3 + c])
    vdot, ddot, af_dot, u, w_hat, w, alpha = closed_loop(
        e1, ff, v, delta, af, d, axis_gains(P.vec, c), P.degree, P.tf, P.a_f, P.input_gain,
        P.p, P.q, P.use_q, P.sign_mode, P.width)
    return v, vdot, ddot, af_dot, u, w_hat, w, alpha, e1


@register_jitable
def rates(P, tv, state, held, noise, s_j, sd_j, out, aux):
    """``axis_rates`` on every axis of the (4, 3) ``state`` into ``out`` (x', v', delta',
    alpha_f') and ``aux`` (u, W_hat, W, alpha); returns the largest stiffness estimate
    (``stiffness``; 0 unless adaptive)."""
    lam = 0.0
    for c in range(3):
        r = axis_rates(P, tv, c, state[X, c], state[V, c], state[DELTA, c], state[AF, c],
                       held, noise[c], s_j, sd_j)
        for i in range(4):
            out[i, c] = r[i]
            aux[i, c] = r[4 + i]
        if P.adaptive:
            g = P.vec
            lam = max(lam, stiffness(P.q, P.use_q, P.tf, g[K2, c], g[K4, c], g[K6, c], g[K7, c],
                                     g[K9, c], r[8], state[V, c] - state[AF, c],
                                     state[AF, c] - r[7], state[V, c] - state[DELTA, c]))
    return lam


@register_jitable
def _slope(z, q):
    """``|z|^(q-1)``, the slope of ``sig(z)^q`` over q; ``z^2`` for the paper's q = 3."""
    if q == 3.0:
        return z * z
    return abs(z) ** (q - 1.0)


@register_jitable
def stiffness(q, use_q, tf, k2, k4, k6, k7, k9, e1, e2, at, pi):
    """Largest local decay rate of the loop's smooth terms on one axis (1/s).

    The Jacobian diagonal of v' in e2 (18), of alpha_f' in at (15), of the observer error
    in Pi (5) and of alpha in the formation error (13). The ``sig^p`` terms are left out:
    their slope is unbounded at 0 and no step resolves it (they chatter at a small
    amplitude instead).
    """
    lam_u = k7 + use_q * q * k9 * _slope(e2, q)
    lam_f = (1.0 + use_q * q * _slope(at, q)) / tf
    lam_o = q * k2 * _slope(pi, q)
    lam_a = k4 + use_q * q * k6 * _slope(e1, q)
    return max(max(lam_u, lam_f), max(lam_o, lam_a))


@register_jitable
def _step(P, tvs, h, state, held, noise, s_j, sd_j, kk, tmp, aux, aux_tmp):
    """One explicit Euler or classical RK4 step of length h on all axes at once (the
    adaptive scheme, whose step couples the axes through the stiffness estimate); ``tvs``
    rows 0, 1, 2 are the times t, t + h/2, t + h and ``kk[0]`` already holds the rates at
    (t, state)."""
    if P.integrator == EULER:
        for i in range(4):
            for c in range(3):
                state[i, c] += h * kk[0, i, c]
        return
    for stage in range(1, 4):
        w = h if stage == 3 else 0.5 * h
        for i in range(4):
            for c in range(3):
                tmp[i, c] = state[i, c] + w * kk[stage - 1, i, c]
        rates(P, tvs[2 if stage == 3 else 1], tmp, held, noise, s_j, sd_j, kk[stage], aux_tmp)
    for i in range(4):
        for c in range(3):
            state[i, c] += h / 6.0 * (kk[0, i, c] + 2.0 * kk[1, i, c] + 2.0 * kk[2, i, c] + kk[3, i, c])


@register_jitable
def _finite(x, v, delta, af):
    return abs(x) < EXPLODED and abs(v) < EXPLODED and abs(delta) < EXPLODED and abs(af) < EXPLODED


@register_jitable(inline='always')
def _euler(x, v, delta, af, r, h):
    """One explicit Euler step of an axis's (x, v, delta, alpha_f) with its rates ``r``."""
    return x + h * r[0], v + h * r[1], delta + h * r[2], af + h * r[3]


@register_jitable
def _euler_3axes(P, state, held, noise, table, aux_first, aux_last, s_j, sd_j):
    """A tick's fixed substeps by explicit Euler, on scalars: the axes are independent
    within a tick (``axis_rates``), and stepping them interleaved in one substep loop lets
    the processor overlap their dependency chains (the loop is latency-bound: each substep
    waits on the last). ``table`` rows are ``_tick_times``. Returns False when the state
    diverges."""
    h = P.tick / P.substeps
    x0, v0, d0, f0 = state[X, 0], state[V, 0], state[DELTA, 0], state[AF, 0]
    x1, v1, d1, f1 = state[X, 1], state[V, 1], state[DELTA, 1], state[AF, 1]
    x2, v2, d2, f2 = state[X, 2], state[V, 2], state[DELTA, 2], state[AF, 2]
    s0, s1, s2 = s_j[0], s_j[1], s_j[2]
    e0, e1, e2 = sd_j[0], sd_j[1], sd_j[2]
    for s in range(P.substeps):
        tv = table[s]
        r0 = axis_rates(P, tv, 0, x0, v0, d0, f0, held, noise[s, 0], s0, e0)
        r1 = axis_rates(P, tv, 1, x1, v1, d1, f1, held, noise[s, 1], s1, e1)
        r2 = axis_rates(P, tv, 2, x2, v2, d2, f2, held, noise[s, 2], s2, e2)
        if s == 0:
            for i in range(4):
                aux_first[i, 0] = r0[4 + i]
                aux_first[i, 1] = r1[4 + i]
                aux_first[i, 2] = r2[4 + i]
        x0, v0, d0, f0 = _euler(x0, v0, d0, f0, r0, h)
        x1, v1, d1, f1 = _euler(x1, v1, d1, f1, r1, h)
        x2, v2, d2, f2 = _euler(x2, v2, d2, f2, r2, h)
        if not (_finite(x0, v0, d0, f0) and _finite(x1, v1, d1, f1) and _finite(x2, v2, d2, f2)):
            return False
    for i in range(4):
        aux_last[i, 0] = r0[4 + i]
        aux_last[i, 1] = r1[4 + i]
        aux_last[i, 2] = r2[4 + i]
    state[X, 0], state[V, 0], state[DELTA, 0], state[AF, 0] = x0, v0, d0, f0
    state[X, 1], state[V, 1], state[DELTA, 1], state[AF, 1] = x1, v1, d1, f1
    state[X, 2], state[V, 2], state[DELTA, 2], state[AF, 2] = x2, v2, d2, f2
    return True


@register_jitable
def _axis_rk4(P, c, state, held, noise, table, aux_first, aux_last, s_j, sd_j):
    """Axis ``c`` of a tick through its fixed substeps by classical RK4, on scalars
    (``table`` rows 3s, 3s+1, 3s+2 are t_s, t_s + h/2, t_s + h). Returns False when the
    state diverges."""
    h = P.tick / P.substeps
    hh = 0.5 * h
    w6 = h / 6.0
    x, v, de, af = state[X, c], state[V, c], state[DELTA, c], state[AF, c]
    for s in range(P.substeps):
        d = noise[s, c]
        r = axis_rates(P, table[3 * s], c, x, v, de, af, held, d, s_j, sd_j)
        if s == 0:
            for i in range(4):
                aux_first[i, c] = r[4 + i]
        r2 = axis_rates(P, table[3 * s + 1], c, x + hh * r[0], v + hh * r[1], de + hh * r[2],
                        af + hh * r[3], held, d, s_j, sd_j)
        r3 = axis_rates(P, table[3 * s + 1], c, x + hh * r2[0], v + hh * r2[1],
                        de + hh * r2[2], af + hh * r2[3], held, d, s_j, sd_j)
        r4 = axis_rates(P, table[3 * s + 2], c, x + h * r3[0], v + h * r3[1], de + h * r3[2],
                        af + h * r3[3], held, d, s_j, sd_j)
        x += w6 * (r[0] + 2.0 * r2[0] + 2.0 * r3[0] + r4[0])
        v += w6 * (r[1] + 2.0 * r2[1] + 2.0 * r3[1] + r4[1])
        de += w6 * (r[2] + 2.0 * r2[2] + 2.0 * r3[2] + r4[2])
        af += w6 * (r[3] + 2.0 * r2[3] + 2.0 * r3[3] + r4[3])
        if not _finite(x, v, de, af):
            return False
    for i in range(4):
        aux_last[i, c] = r[4 + i]
    state[X, c], state[V, c], state[DELTA, c], state[AF, c] = x, v, de, af
    return True


@register_jitable
def _tick(P, k, state, held, noise, table, aux_first, aux_last, everyone):
    """Integrate tick k (from t = k*tick to (k+1)*tick) in place; the one tick of every
    engine. ``table`` holds ``_tick_times`` for fixed substeps (unused when adaptive).
    Returns (status, largest refinement)."""
    if not P.adaptive:
        return _fixed_tick(P, state, held, noise, table, aux_first, aux_last)
    return _adaptive_tick(P, k, state, held, noise, aux_first, aux_last, everyone)


@register_jitable
def _fixed_tick(P, state, held, noise, table, aux_first, aux_last):
    """A tick of fixed substeps: Euler on the three axes interleaved, RK4 one axis after
    the other."""
    K = P.nbr.shape[0]
    if P.integrator == EULER:
        s_j = np.empty((3, K))
        sd_j = np.empty((3, K))
        if not _euler_3axes(P, state, held, noise, table, aux_first, aux_last, s_j, sd_j):
            return DIVERGED, 1
        return OK, 1
    s_j = np.empty(K)
    sd_j = np.empty(K)
    for c in range(3):
        if not _axis_rk4(P, c, state, held, noise, table, aux_first, aux_last, s_j, sd_j):
            return DIVERGED, 1
    return OK, 1


@register_jitable
def _adaptive_tick(P, k, state, held, noise, aux_first, aux_last, everyone):
    """A tick of stiffness-adaptive steps inside each substep: dt = stability_factor / lambda."""
    K = P.nbr.shape[0]
    s_j = np.empty(K)
    sd_j = np.empty(K)
    kk = np.empty((4, 4, 3))
    tmp = np.empty((4, 3))
    aux_tmp = np.empty((4, 3))
    tvs = np.empty((3, 6 + 6 * P.phases.shape[0]))
    h = P.tick / P.substeps
    t_tick = k * P.tick
    most = 1
    for s in range(P.substeps):
        t = t_tick + s * h
        tau = 0.0
        steps = 0
        while tau < h:
            ts = t + tau
            _time_values(P, ts, tvs[0], everyone)
            lam = rates(P, tvs[0], state, held, noise[s], s_j, sd_j, kk[0], aux_last)
            dt = h - tau
            if lam * dt > P.stability_factor:
                dt = P.stability_factor / lam
            if P.integrator != EULER:
                _time_values(P, ts + 0.5 * dt, tvs[1], everyone)
                _time_values(P, ts + dt, tvs[2], everyone)
            _step(P, tvs, dt, state, held, noise[s], s_j, sd_j, kk, tmp, aux_last, aux_tmp)
            if s == 0 and steps == 0:
                aux_first[:, :] = aux_last
            tau = h if dt == h - tau else tau + dt
            steps += 1
            if steps > P.max_refine:
                return TOO_STIFF, steps
        most = max(most, steps)
        for i in range(4):
            for c in range(3):
                if not (abs(state[i, c]) < EXPLODED):
                    return DIVERGED, most
    return OK, most


@register_jitable
def _table(P):
    rows = 1 if P.adaptive else P.substeps * (1 if P.integrator == EULER else 3)
    return np.empty((rows, 6 + 6 * P.phases.shape[0]))


@register_jitable
def _record_and_trigger(k, state, aux_first, aux_last, rec, last, eps_x, eps_v):
    """The record rows of tick k (``RECORD_ROWS``) and the trigger of eq. (11); on a
    trigger ``last`` becomes (x, v). Returns whether the agent broadcasts."""
    for c in range(3):
        if k == 0:
            rec[2, 0, c] = aux_first[U, c]
            rec[3, 0, c] = aux_first[W_HAT, c]
            rec[4, 0, c] = aux_first[W, c]
        rec[0, k + 1, c] = state[X, c]
        rec[1, k + 1, c] = state[V, c]
        rec[2, k + 1, c] = aux_last[U, c]
        rec[3, k + 1, c] = aux_last[W_HAT, c]
        rec[4, k + 1, c] = aux_last[W, c]
    if _should_trigger(state, last, eps_x, eps_v):
        for c in range(3):
            last[c] = state[X, c]
            last[3 + c] = state[V, c]
        return True
    return False


@compiled
def agent_tick(P, k, state, held, noise, aux_first, aux_last):
    """Integrate tick k (from t = k*tick to (k+1)*tick) in place.

    ``state`` (4, 3): x, v, delta, alpha_f. ``held`` (K, 6): neighbours' x^c, x'^c.
    ``noise`` (substeps, 3): d_i per substep. ``aux_first``/``aux_last`` (4, 3): u, W_hat,
    W, alpha of the first and the last evaluation. Returns (status, largest refinement).
    """
    table = _table(P)
    if not P.adaptive:
        _tick_times(P, k, table, False)
    return _tick(P, k, state, held, noise, table, aux_first, aux_last, False)


@compiled
def agent_step(fp, ip, vec, nbr, a, phases, offsets, k, state, held, noise, aux_first, aux_last,
               rec, last, eps_x, eps_v):
    """``agent_tick`` on the ``pack``-ed parameters, then the record rows and the trigger
    (``_record_and_trigger``): FollowerAgent.step in one compiled call.
    Returns (status, largest refinement, triggered)."""
    P = unpack(fp, ip, vec, nbr, a, phases, offsets)
    table = _table(P)
    if not P.adaptive:
        _tick_times(P, k, table, False)
    status, most = _tick(P, k, state, held, noise, table, aux_first, aux_last, False)
    if status != OK:
        return status, most, False
    return status, most, _record_and_trigger(k, state, aux_first, aux_last, rec, last, eps_x, eps_v)


@compiled
def group_ticks(fp, ip, vec, nbr, nbr_start, a, phases, offsets, k0, nk, states, bcast, noise,
                aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired, refine):
    """Ticks k0 .. k0+nk-1 of every follower of a run in one call (run_reference).

    Row i of ``fp, ip, vec, states, bcast (N, 6), aux_*, rec (N, 5, n+1, 3), last (N, 6)``
    belongs to follower i; its neighbours are ``nbr[nbr_start[i]:nbr_start[i+1]]`` (with
    weights ``a``). ``noise`` (N, >= nk, substeps, 3) starts at tick k0. Each tick every
    agent runs the same ``_tick`` and ``_record_and_trigger`` as ``agent_step`` with
    ``held`` gathered from ``bcast``; broadcasts are delivered after all agents stepped.
    Trigger ticks go to ``fired[i, :n_fired[i]]``; ``refine`` keeps the largest refinement.
    Returns (status, agent, tick) of a failure, or (OK, -1, -1).
    """
    N = states.shape[0]
    params = [unpack(fp[i], ip[i], vec[i], nbr[nbr_start[i]:nbr_start[i + 1]],
                      a[nbr_start[i]:nbr_start[i + 1]], phases, offsets) for i in range(N)]
    P0 = params[0]
    table = _table(P0)
    held = [np.empty((nbr_start[i + 1] - nbr_start[i], 6)) for i in range(N)]
    went = np.zeros(N, dtype=np.bool_)
    for kk in range(nk):
        k = k0 + kk
        if not P0.adaptive:
            _tick_times(P0, k, table, True)
        for i in range(N):
            P = params[i]
            h_i = held[i]
            for r in range(P.nbr.shape[0]):
                for c in range(6):
                    h_i[r, c] = bcast[P.nbr[r], c]
            status, most = _tick(P, k, states[i], h_i, noise[i, kk], table, aux_first[i],
                                 aux_last[i], True)
            refine[i] = max(refine[i], most)
            if status != OK:
                return status, i, k
        end_group_tick(k, states, aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired,
                       went, bcast)
    return OK, -1, -1


@register_jitable
def end_group_tick(k, states, aux_first, aux_last, rec, last, eps_x, eps_v, fired, n_fired,
                   went, bcast):
    """After every follower of a group stepped tick k: each one's record rows and trigger
    (``_record_and_trigger``; trigger ticks into ``fired``), then the broadcasts delivered
    into ``bcast``, held by the neighbours from tick k+1."""
    N = states.shape[0]
    for i in range(N):
        went[i] = _record_and_trigger(k, states[i], aux_first[i], aux_last[i], rec[i],
                                      last[i], eps_x, eps_v)
        if went[i]:
            fired[i, n_fired[i]] = k
            n_fired[i] += 1
    for i in range(N):
        if went[i]:
            for c in range(6):
                bcast[i, c] = last[i, c]


@compiled
def initial_filter(P, state, held):
    """``alpha_f(0) = alpha(0)`` (below eq. (15)): the virtual control at t = 0."""
    K = P.nbr.shape[0]
    out = np.empty((4, 3))
    aux = np.empty((4, 3))
    tv = np.empty(6 + 6 * P.phases.shape[0])
    _time_values(P, 0.0, tv, False)
    rates(P, tv, state, held, np.zeros(3), np.empty(K), np.empty(K), out, aux)
    state[AF, :] = aux[ALPHA, :]


# ----------------------------------------------------------------------------- numpy reference

def agent_tick_numpy(P: AgentParams, k: int, state: np.ndarray, held: np.ndarray,
                     noise: np.ndarray, aux_first: np.ndarray, aux_last: np.ndarray):
    """The same tick written with numpy on (3,) vectors (explicit Euler or RK4, no
    adaptive refinement): the readable reference the compiled kernel is tested against."""
    if P.adaptive:
        raise NotImplementedError("the numpy reference covers fixed substeps only")
    h = P.tick / P.substeps
    x_c, xdot_c = held[:, :3], held[:, 3:]
    g = P.vec

    def f(t, y, d):
        x0 = leader_state(P.leader_code, P.leader_r, P.leader_omega, P.leader_vz,
                          g[LEADER_ORIGIN], g[LEADER_VELOCITY], t)
        x0, x0dot = np.array(x0[:3]), np.array(x0[3:])
        own = np.array(formation_offset(P.shape_code, P.radius, P.shape_omega, P.phases,
                                        P.offsets, P.index, t))
        nb = np.array([formation_offset(P.shape_code, P.radius, P.shape_omega, P.phases,
                                        P.offsets, j, t) for j in P.nbr]).reshape(-1, 6)
        x, v, delta, af = y
        e1 = formation_error(x, own[:3], x0, P.b, P.a, x_c, nb[:, :3])                     # (14)
        ff = feedforward(P.a, xdot_c, nb[:, 3:], P.b, x0dot, P.degree, own[3:])
        alpha = virtual_control(e1, ff, P.degree, g[K4], g[K5], g[K6], g[GAMMA], P.p, P.q,
                                P.use_q, P.sign_mode, P.width)                           # (13)
        af_dot = filter_rate(af, alpha, P.tf, P.a_f, P.p, P.q, P.use_q, P.sign_mode, P.width)  # (15)
        w_hat = observer_estimate(v - delta, g[K1], g[K2], g[K3], P.p, P.q, P.sign_mode, P.width)  # (5)
        u = control_law(v - af, w_hat, af_dot, g[K7], g[K8], g[K9], P.p, P.q, P.use_q,
                        P.input_gain)                                                     # (16), (18)
        w = lumped_disturbance(v, g[GRAVITY], g[DRAG], d)                                 # (3)
        dy = np.stack([v, acceleration(w, P.input_gain, u), observer_rate(w_hat, P.input_gain, u), af_dot])
        return dy, np.stack([u, w_hat, w, alpha])

    for s in range(P.substeps):
        t = k * P.tick + s * h
        k1, aux = f(t, state, noise[s])
        if s == 0:
            aux_first[:] = aux
        aux_last[:] = aux
        if P.integrator == EULER:
            state += h * k1
        else:
            k2, _ = f(t + h / 2, state + h / 2 * k1, noise[s])
            k3, _ = f(t + h / 2, state + h / 2 * k2, noise[s])
            k4, _ = f(t + h, state + h * k3, noise[s])
            state += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.abs(state) < EXPLODED):
            return DIVERGED, 1
    return OK, 1
