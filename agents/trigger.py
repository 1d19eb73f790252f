"""Event trigger, eqs. (10)-(11), and the no-Zeno bound of Theorem 2.

The paper's rule as the compiled kernel decides it; the trigger families built on it (model-
based, dynamic, periodic checking, relative thresholds) are in ``agents/triggers.py``.
"""

from __future__ import annotations

import numpy as np


def should_trigger(x, xdot, x_c, xdot_c, eps_x: float, eps_v: float) -> bool:
    """Eq. (11): broadcast when ``||x - x^c|| >= eps1`` or ``||x' - x'^c|| >= eps2``.

    ``x^c, x'^c`` are the agent's own last broadcast (eq. (10)).
    """
    return bool(np.linalg.norm(x - x_c) >= eps_x or np.linalg.norm(xdot - xdot_c) >= eps_v)


def inter_event_lower_bound(eps_x: float, eps_v: float, l_x: float, l_v: float) -> float:
    """Theorem 2: inter-event time ``>= min(eps1 / (2 L_x), eps2 / (2 L_v))``,
    ``L_x >= ||x'||``, ``L_v >= ||x''||``."""
    return min(eps_x / (2 * l_x), eps_v / (2 * l_v))
