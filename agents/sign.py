"""The signed powers and sign functions of the paper: ``sig(z)^r`` and ``sgn`` (Remark 5).

Every function here is element-wise: it takes a float or an array of any shape, so the
readable numpy reference calls it on (3,) or (N, 3) arrays and the compiled kernel calls
it on scalars, one axis at a time (``register_jitable`` keeps one source for both).
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

#: ``sign`` modes: the discontinuous sign, or the smooth ``tanh(z / width)`` of Remark 5.
SGN = 0
TANH = 1
ONE_THIRD = 1.0 / 3.0


@register_jitable
def sig(z, r):
    """``sig(z)^r = |z|^r sgn(z)`` (Notation, Section 2).

    The paper's exponents have exact fast forms: ``r = 3`` is ``z^3`` and ``r = 1/3`` is
    ``cbrt(z)`` (a general ``pow`` costs several times more in the hot loop).
    """
    if r == 3.0:
        return z * z * z
    if abs(r - ONE_THIRD) < 1e-15:
        return np.cbrt(z)
    return np.abs(z) ** r * np.sign(z)


@register_jitable
def sgn(z, mode, width):
    """``sgn(z)``, or ``tanh(z / width)`` when ``mode == TANH`` (Remark 5)."""
    if mode == TANH:
        return np.tanh(z / width)
    return np.sign(z)
