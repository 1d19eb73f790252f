"""One follower's fixed parameters as the compiled kernels take them: ``AgentParams``, and
``pack``/``unpack`` to carry it across a compiled call as plain arrays."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

#: ``AgentParams.integrator``
EULER = 0
RK4 = 1

#: rows of ``AgentParams.vec`` (3,)-vectors: the diagonal gains of Table 3, the drag
#: diagonal ``C``, gravity ``g`` and the leader's origin and velocity (line trajectory).
VEC_ROWS = ("k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8", "k9", "gamma",
            "drag", "gravity", "leader_origin", "leader_velocity")
K1, K2, K3, K4, K5, K6, K7, K8, K9, GAMMA, DRAG, GRAVITY, LEADER_ORIGIN, LEADER_VELOCITY = range(14)


class AgentParams(NamedTuple):
    """Everything one follower's loop needs, fixed for the run (numba-friendly).

    The (3,)-vectors are rows of one array ``vec`` (names in ``VEC_ROWS``): a tuple
    member that is an array costs an atomic reference count each time the tuple crosses a
    compiled call, so the fourteen of them travel as one (docs/performance.md).
    """

    index: int  # type: ignore[assignment]  # the follower's index, named over tuple.index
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


#: float and int members of AgentParams, in the order of ``pack``'s two arrays
FLOAT_FIELDS = ("b", "degree", "tf", "a_f", "p", "q", "use_q", "width", "input_gain",
                "leader_r", "leader_omega", "leader_vz", "radius", "shape_omega", "tick",
                "stability_factor")
INT_FIELDS = ("index", "sign_mode", "leader_code", "shape_code", "substeps", "integrator",
              "adaptive", "max_refine")


#: ``pack``'s seven arrays
Packed = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def pack(P: AgentParams) -> Packed:
    """``AgentParams`` as plain arrays ``(fp, ip, vec, nbr, a, phases, offsets)``.

    A compiled call unboxes a NamedTuple of 29 members field by field (~10 us); arrays
    cross the call boundary cheaply and ``unpack`` rebuilds the same tuple inside.
    """
    fp = np.array([float(getattr(P, name)) for name in FLOAT_FIELDS])
    ip = np.array([int(getattr(P, name)) for name in INT_FIELDS], dtype=np.int64)
    return (fp, ip, np.ascontiguousarray(P.vec, dtype=float),
            np.ascontiguousarray(P.nbr, dtype=np.int64), np.ascontiguousarray(P.a, dtype=float),
            np.ascontiguousarray(P.phases, dtype=float), np.ascontiguousarray(P.offsets, dtype=float))


@register_jitable
def unpack(fp, ip, vec, nbr, a, phases, offsets):
    return AgentParams(ip[0], nbr, a, fp[0], fp[1], vec, fp[2], fp[3], fp[4], fp[5], fp[6],
                       ip[1], fp[7], fp[8], ip[2], fp[9], fp[10], fp[11], ip[3], fp[12],
                       fp[13], phases, offsets, fp[14], ip[4], ip[5], ip[6] != 0, fp[15], ip[7])
