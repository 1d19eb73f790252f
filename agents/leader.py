"""The leader's known trajectory, eq. (2) and Assumption 3.

``leader_state`` returns ``(x, y, z, vx, vy, vz)`` for a float time (the compiled kernel)
or for an array of times (plots, error series), from the same source.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

SPIRAL = 0
CIRCLE = 1
LINE = 2
TRAJECTORIES = {"spiral": SPIRAL, "circle": CIRCLE, "line": LINE}


@register_jitable
def leader_state(code, r, omega, vz, origin, velocity, t):
    """Position and velocity of the leader at time ``t``.

    - spiral (Section 5): ``x0 = origin + (r t cos wt, r t sin wt, vz t)``
    - circle: ``x0 = origin + (r cos wt, r sin wt, vz t)``
    - line: ``x0 = origin + velocity t``
    """
    if code == SPIRAL:
        c = np.cos(omega * t)
        s = np.sin(omega * t)
        return (origin[0] + r * t * c, origin[1] + r * t * s, origin[2] + vz * t,
                r * c - r * t * omega * s, r * s + r * t * omega * c, vz + 0.0 * t)
    if code == CIRCLE:
        c = np.cos(omega * t)
        s = np.sin(omega * t)
        return (origin[0] + r * c, origin[1] + r * s, origin[2] + vz * t,
                -r * omega * s, r * omega * c, vz + 0.0 * t)
    return (origin[0] + velocity[0] * t, origin[1] + velocity[1] * t,
            origin[2] + velocity[2] * t,
            velocity[0] + 0.0 * t, velocity[1] + 0.0 * t, velocity[2] + 0.0 * t)


def leader_trajectory(spec, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Leader position and velocity over the times ``t`` (K,), as two (K, 3) arrays."""
    t = np.asarray(t, dtype=float)
    out = leader_state(spec.code, spec.r, spec.omega, spec.vz, spec.origin, spec.velocity, t)
    out = np.broadcast_arrays(*out)
    return np.stack(out[:3], axis=-1), np.stack(out[3:], axis=-1)
