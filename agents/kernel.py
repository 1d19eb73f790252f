"""One follower's loop over one tick: the compiled kernel and its numpy reference.

The tick (Section "Time scheme" of the README): the agent integrates its own closed loop
(1), (4)-(5), (13), (15), (18) over ``substeps`` local steps with its neighbours' last
broadcasts ``x_j^c, x_j'^c`` held; the leader trajectory and the offsets are evaluated at
each (sub)step's time; the disturbance ``d_i`` is one Gaussian draw per substep, held over
the substep. With ``adaptive`` each substep is covered by as many steps as the state's
stiffness asks for, ``dt = stability_factor / lambda`` from a stiffness estimate
``lambda`` of the current state (see ``stiffness``), at most ``max_refine`` per substep,
so the stiff far-from-formation transient stays stable and costs only the steps it needs.

``agent_tick`` (numba, one axis at a time on scalars, no allocation in the loop) and
``agent_tick_numpy`` (numpy on (3,) vectors, readable) call the same element-wise
functions of agents/ and are tested equal.
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import config as numba_config
from numba import njit
from numba.extending import register_jitable

from zenform.agents.control_law import control_law, feedforward, formation_error, virtual_control
from zenform.agents.dynamics import acceleration, lumped_disturbance
from zenform.agents.filter import filter_rate
from zenform.agents.formation import formation_offset
from zenform.agents.leader import leader_state
from zenform.agents.observer import observer_estimate, observer_rate



def _cache_dir() -> str:
    """numba's on-disk cache, keyed on every source file of agents/.

    numba checks only the jitted function's own file, so an edit to an inlined helper in
    another module (sign.py, observer.py, ...) would load a stale kernel: the digest in the
    folder name makes such an edit compile afresh.
    """
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + path.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "zenform", "numba")
    return os.path.join(base, digest.hexdigest()[:16])


def compiled(fn):
    """``njit(cache=True)`` with the cache in ``_cache_dir()`` (numba's global setting is
    left as it was)."""
    old = numba_config.CACHE_DIR
    numba_config.CACHE_DIR = _cache_dir()
    try:
        return njit(cache=True, error_model="numpy")(fn)
    finally:
        numba_config.CACHE_DIR = old


EULER = 0
RK4 = 1

#: status codes of agent_tick
OK = 0
DIVERGED = 1
TOO_STIFF = 2

#: beyond this magnitude a state component counts as exploding
EXPLODED = 1e12


#: rows of ``AgentParams.vec`` (3,)-vectors: the diagonal gains of Table 3, the drag
#: diagonal ``C``, gravity ``g`` and the leader's origin and velocity (line trajectory).
VEC_ROWS = ("k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8", "k9", "gamma",
            "drag", "gravity", "leader_origin", "leader_velocity")
K1, K2, K3, K4, K5, K6, K7, K8, K9, GAMMA, DRAG, GRAVITY, LEADER_ORIGIN, LEADER_VELOCITY = range(14)


class AgentParams(NamedTuple):
    """Everything one follower's loop needs, fixed for the run (numba-friendly).

    The (3,)-vectors are rows of one array ``vec`` (names in ``VEC_ROWS``): a tuple
    member that is an array costs an atomic reference count each time the tuple crosses a
    compiled call, and with fourteen of them that was half the substep's time.
    """

    index: int
    nbr: np.ndarray          # (K,) int64 neighbour ids
    a: np.ndarray            # (K,) float a_ij
    b: float                 # leader weight b_i
    degree: float            # d_i + b_i
    vec: np.ndarray          # (14, 3), rows VEC_ROWS; k2 is zero for the finite-time observer
    tf: float
    a_f: float
    p: float
    q: float
    use_q: float             # 1.0 fixed-time law, 0.0 finite-time comparator (Sec. 5.2)
    sign_mode: int
    width: float
    input_gain: float        # M_i = 1 / m_i
    leader_code: int         # Assumption 3: the leader trajectory is known
    leader_r: float
    leader_omega: float
    leader_vz: float
    shape_code: int
    radius: float
    shape_omega: float
    phases: np.ndarray       # (N,)
    offsets: np.ndarray      # (N, 3)
    tick: float
    substeps: int
    integrator: int
    adaptive: bool
    stability_factor: float
    max_refine: int

    def gain(self, name: str) -> np.ndarray:
        return self.vec[VEC_ROWS.index(name)]


# state rows of the (4, 3) buffer; AgentState in agent.py names them
X, V, DELTA, AF = 0, 1, 2, 3
# aux rows returned by a rates evaluation
U, W_HAT, W, ALPHA = 0, 1, 2, 3


@register_jitable
def _neighbour_offsets(P, t, s_j, sd_j):
    """The neighbours' offsets and rates at time t, into s_j, sd_j (K, 3)."""
    for r in range(P.nbr.shape[0]):
        o = formation_offset(P.shape_code, P.radius, P.shape_omega, P.phases, P.offsets, P.nbr[r], t)
        for c in range(3):
            s_j[r, c] = o[c]
            sd_j[r, c] = o[3 + c]


@register_jitable
def rates(P, t, state, held, noise, s_j, sd_j, out, aux):
    """Right-hand side of the agent's closed loop at time t; returns a stiffness estimate.

    ``out`` (4, 3) receives ``(x', v', delta', alpha_f')``; ``aux`` (4, 3) receives
    ``(u, W_hat, W, alpha)``. ``P`` is unpacked here once: passing the tuple of arrays
    down to per-axis helpers costs a reference count per member and call.
    """
    g = P.vec
    x0 = leader_state(P.leader_code, P.leader_r, P.leader_omega, P.leader_vz,
                      g[LEADER_ORIGIN], g[LEADER_VELOCITY], t)
    own = formation_offset(P.shape_code, P.radius, P.shape_omega, P.phases, P.offsets, P.index, t)
    _neighbour_offsets(P, t, s_j, sd_j)
    a, b, degree, p, q, use_q, mode, width = P.a, P.b, P.degree, P.p, P.q, P.use_q, P.sign_mode, P.width
    m, tf, a_f = P.input_gain, P.tf, P.a_f
    lam = 0.0
    for c in range(3):
        x, v, delta, af = state[X, c], state[V, c], state[DELTA, c], state[AF, c]
        e1 = formation_error(x, own[c], x0[c], b, a, held[:, c], s_j[:, c])                  # (14)
        ff = feedforward(a, held[:, 3 + c], sd_j[:, c], b, x0[3 + c], degree, own[3 + c])
        alpha = virtual_control(e1, ff, degree, g[K4, c], g[K5, c], g[K6, c], g[GAMMA, c],
                                p, q, use_q, mode, width)                                  # (13)
        af_dot = filter_rate(af, alpha, tf, a_f, p, q, use_q, mode, width)                  # (15)
        e2 = v - af                                                                        # (16)
        w_hat = observer_estimate(v - delta, g[K1, c], g[K2, c], g[K3, c], p, q, mode, width)  # (5)
        u = control_law(e2, w_hat, af_dot, g[K7, c], g[K8, c], g[K9, c], p, q, use_q, m)      # (18)
        w = lumped_disturbance(v, g[GRAVITY, c], g[DRAG, c], noise[c])                      # (3)
        out[X, c] = v                                                                      # (1), P = I, Q = 0
        out[V, c] = acceleration(w, m, u)                                                  # (1)
        out[DELTA, c] = observer_rate(w_hat, m, u)                                         # (4)
        out[AF, c] = af_dot                                                                # (15)
        aux[U, c] = u
        aux[W_HAT, c] = w_hat
        aux[W, c] = w
        aux[ALPHA, c] = alpha
        if P.adaptive:
            lam = max(lam, stiffness(q, use_q, tf, g[K2, c], g[K4, c], g[K6, c], g[K7, c],
                                     g[K9, c], e1, e2, af - alpha, v - delta))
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
def _step(P, t, h, state, held, noise, s_j, sd_j, k1, k2, k3, k4, tmp, aux, aux_tmp):
    """One explicit Euler or classical RK4 step of length h; returns the stiffness estimate."""
    lam = rates(P, t, state, held, noise, s_j, sd_j, k1, aux)
    if P.integrator == EULER:
        for i in range(4):
            for c in range(3):
                state[i, c] += h * k1[i, c]
        return lam
    for i in range(4):
        for c in range(3):
            tmp[i, c] = state[i, c] + 0.5 * h * k1[i, c]
    rates(P, t + 0.5 * h, tmp, held, noise, s_j, sd_j, k2, aux_tmp)
    for i in range(4):
        for c in range(3):
            tmp[i, c] = state[i, c] + 0.5 * h * k2[i, c]
    rates(P, t + 0.5 * h, tmp, held, noise, s_j, sd_j, k3, aux_tmp)
    for i in range(4):
        for c in range(3):
            tmp[i, c] = state[i, c] + h * k3[i, c]
    rates(P, t + h, tmp, held, noise, s_j, sd_j, k4, aux_tmp)
    for i in range(4):
        for c in range(3):
            state[i, c] += h / 6.0 * (k1[i, c] + 2.0 * k2[i, c] + 2.0 * k3[i, c] + k4[i, c])
    return lam


@compiled
def agent_tick(P, k, state, held, noise, aux_first, aux_last):
    """Integrate tick k (from t = k*tick to (k+1)*tick) in place.

    ``state`` (4, 3): x, v, delta, alpha_f. ``held`` (K, 6): neighbours' x^c, x'^c.
    ``noise`` (substeps, 3): d_i per substep. ``aux_first``/``aux_last`` (4, 3): u, W_hat,
    W, alpha of the first and the last evaluation. Returns (status, largest refinement).
    """
    K = P.nbr.shape[0]
    s_j = np.empty((K, 3))
    sd_j = np.empty((K, 3))
    k1 = np.empty((4, 3))
    k2 = np.empty((4, 3))
    k3 = np.empty((4, 3))
    k4 = np.empty((4, 3))
    tmp = np.empty((4, 3))
    aux_tmp = np.empty((4, 3))
    h = P.tick / P.substeps
    t_tick = k * P.tick
    most = 1
    for s in range(P.substeps):
        t = t_tick + s * h
        if P.adaptive:
            # stiffness-adaptive steps inside the substep: dt = stability_factor / lambda
            tau = 0.0
            steps = 0
            while tau < h:
                lam = rates(P, t + tau, state, held, noise[s], s_j, sd_j, k1, aux_last)
                dt = h - tau
                if lam * dt > P.stability_factor:
                    dt = P.stability_factor / lam
                _step(P, t + tau, dt, state, held, noise[s], s_j, sd_j, k1, k2, k3, k4, tmp,
                      aux_last, aux_tmp)
                if s == 0 and steps == 0:
                    aux_first[:, :] = aux_last
                tau = h if dt == h - tau else tau + dt
                steps += 1
                if steps > P.max_refine:
                    return TOO_STIFF, steps
            most = max(most, steps)
        else:
            _step(P, t, h, state, held, noise[s], s_j, sd_j, k1, k2, k3, k4, tmp, aux_last, aux_tmp)
            if s == 0:
                aux_first[:, :] = aux_last
        for i in range(4):
            for c in range(3):
                z = state[i, c]
                if not (abs(z) < EXPLODED):
                    return DIVERGED, most
    return OK, most


@compiled
def initial_filter(P, state, held):
    """``alpha_f(0) = alpha(0)`` (below eq. (15)): the virtual control at t = 0."""
    K = P.nbr.shape[0]
    out = np.empty((4, 3))
    aux = np.empty((4, 3))
    rates(P, 0.0, state, held, np.zeros(3), np.empty((K, 3)), np.empty((K, 3)), out, aux)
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
