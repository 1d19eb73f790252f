"""Desired time-varying formation offsets ``sigma_i,1`` and their rates ``sigma_i,2`` (Table 2).

``formation_offset`` returns ``(px, py, pz, vx, vy, vz)`` for follower ``k``; it accepts a
float time (compiled kernel) or an array of times (numpy), from one source.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from zenform.agents.leader import leader_trajectory

ROTATING_POLYGON = 0
OFFSETS = 1
SHAPES = {"rotating_polygon": ROTATING_POLYGON, "offsets": OFFSETS}


@register_jitable
def formation_offset(code, radius, omega, phases, offsets, k, t):
    """Offset of follower ``k`` at time ``t`` and its time derivative.

    - rotating_polygon (Section 5): ``sigma_k = R (cos th_k, sin th_k, 0)``,
      ``th_k = omega t + phase_k``, ``sigma_k' = R omega (-sin th_k, cos th_k, 0)``
    - offsets: constant ``sigma_k = offsets[k]``, ``sigma_k' = 0``
    """
    if code == ROTATING_POLYGON:
        th = omega * t + phases[k]
        c = np.cos(th)
        s = np.sin(th)
        return (radius * c, radius * s, 0.0 * t,
                -radius * omega * s, radius * omega * c, 0.0 * t)
    z = 0.0 * t
    return (offsets[k, 0] + z, offsets[k, 1] + z, offsets[k, 2] + z, z, z, z)


def formation_trajectory(spec, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offsets and their rates over the times ``t`` (K,), as two (K, N, 3) arrays."""
    t = np.asarray(t, dtype=float)
    pos, vel = [], []
    for k in range(spec.n):
        out = np.broadcast_arrays(*formation_offset(
            spec.code, spec.radius, spec.omega, spec.phases, spec.offsets, k, t))
        pos.append(np.stack(out[:3], axis=-1))
        vel.append(np.stack(out[3:], axis=-1))
    return np.stack(pos, axis=-2), np.stack(vel, axis=-2)


def formation_error_series(leader, formation, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``x_i - x_0 - sigma_i`` over time: the leader and formation specs, (K,) times and
    (K, N, 3) positions."""
    x0, _ = leader_trajectory(leader, t)
    sigma, _ = formation_trajectory(formation, t)
    return x - x0[:, None, :] - sigma


def polygon_order(spec) -> np.ndarray:
    """Followers in the order of their formation angle, so the formation polygon is unbroken.

    ``spec`` is a formation spec or anything with one as ``.formation`` (a scenario). The
    angle is the phase ``th_k`` of the rotating polygon (Section 5; the rotation ``omega t``
    is common to all, so the order holds at every t), or ``atan2(y, x)`` of a fixed offset.
    """
    formation = getattr(spec, "formation", spec)
    if formation.code == ROTATING_POLYGON:
        return np.argsort(np.asarray(formation.phases, dtype=float) % (2 * np.pi))
    offsets = np.asarray(formation.offsets, dtype=float)
    return np.argsort(np.arctan2(offsets[:, 1], offsets[:, 0]))
