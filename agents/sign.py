"""The signed powers and sign functions of the paper: ``sig(z)^r`` and ``sgn`` (Remark 5).

Every function here is element-wise: it takes a float or an array of any shape, so the
readable numpy reference calls it on (3,) or (N, 3) arrays and the compiled kernel calls
it on scalars, one axis at a time (``register_jitable`` keeps one source for both).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic, overload, register_jitable

#: ``sign`` modes: the discontinuous sign, or the smooth ``tanh(z / width)`` of Remark 5.
SGN = 0
TANH = 1
ONE_THIRD = 1.0 / 3.0


@register_jitable
def is_cube(r):
    """``sig(z)^r`` is ``z^3``."""
    return r == 3.0


@register_jitable
def is_cube_root(r):
    """``sig(z)^r`` is ``cbrt(z)`` (r is 1/3 to within 1e-15)."""
    return abs(r - ONE_THIRD) < 1e-15


@register_jitable
def sig(z, r):
    """``sig(z)^r = |z|^r sgn(z)`` (Notation, Section 2).

    The paper's exponents have exact fast forms: ``r = 3`` is ``z^3`` and ``r = 1/3`` is
    ``cbrt(z)`` (a general ``pow`` costs several times more in the hot loop).
    """
    if is_cube(r):
        return z * z * z
    if is_cube_root(r):
        return cbrt(z)
    return np.abs(z) ** r * np.sign(z)


@register_jitable
def sgn(z, mode, width):
    """``sgn(z)``, or ``tanh(z / width)`` when ``mode == TANH`` (Remark 5)."""
    if mode == TANH:
        return np.tanh(z / width)
    return np.sign(z)


# ----------------------------------------------------------------------------- cube root

def cbrt(z):
    """``np.cbrt``; in compiled code the same function as glibc's, inlined (``_cbrt``)."""
    return np.cbrt(z)


@intrinsic
def _bits(typingctx, x):
    """The IEEE-754 bits of a float64 as an int64."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic
def _from_bits(typingctx, i):
    """The float64 whose IEEE-754 bits are the int64 ``i``."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


CBRT2 = 1.2599210498948731648            # 2^(1/3)
SQR_CBRT2 = 1.5874010519681994748        # 2^(2/3)


@register_jitable(inline="always")
def _cbrt(x):
    """glibc 2.36's ``cbrt`` (sysdeps/ieee754/dbl-64/s_cbrt.c), operation for operation.

    ``frexp`` and ``ldexp`` become exponent-field arithmetic, so the whole function
    inlines into the kernel's loop, where glibc's call (with its own calls to ``frexp`` and
    ``scalbn``) cannot (docs/performance.md). Written without branches (the special cases and
    the subnormal scaling are computed and selected), so a loop of it over an array
    vectorizes (agents/lanes.py); the selected values are glibc's. tests/agents/test_sign.py
    checks every result against ``np.cbrt`` (this machine's libm) bit for bit.
    """
    bits = _bits(x)
    special = ((bits >> 52) & 0x7FF) == 0x7FF or (bits & 0x7FFFFFFFFFFFFFFF) == 0   # NaN, +-inf, +-0
    subnormal = ((bits >> 52) & 0x7FF) == 0             # scaled by 2^54 first
    scaled = _bits(_from_bits(bits & 0x7FFFFFFFFFFFFFFF) * 18014398509481984.0)
    b = scaled if subnormal else bits
    xe = ((b >> 52) & 0x7FF) - 1022 - (54 if subnormal else 0)   # frexp: |x| = xm 2^xe, xm in [0.5, 1)
    xm = _from_bits((b & 0xFFFFFFFFFFFFF) | (1022 << 52))
    u = (0.354895765043919860
         + ((1.50819193781584896
             + ((-2.11499494167371287
                 + ((2.44693122563534430
                     + ((-1.83469277483613086
                         + (0.784932344976639262 - 0.145263899385486377 * xm)
                         * xm)
                        * xm))
                    * xm))
                * xm))
            * xm))
    t2 = u * u * u
    e3 = xe // 3 if xe >= 0 else -((-xe) // 3)         # C's truncating xe / 3 and xe % 3
    r = xe - 3 * e3
    factor = 1.0 / SQR_CBRT2 if r == -2 else (1.0 / CBRT2 if r == -1 else (
        CBRT2 if r == 1 else (SQR_CBRT2 if r == 2 else 1.0)))
    ym = u * (t2 + 2.0 * xm) / (2.0 * t2 + xm) * factor
    ym = ym if x > 0.0 else -ym
    y = ym * _from_bits((e3 + 1023) << 52)              # ldexp(ym, e3), exact: 2^e3 is normal
    return x + x if special else y


@overload(cbrt, inline="always")
def _cbrt_overload(z):
    if isinstance(z, types.Float):
        return lambda z: _cbrt(z)
    return lambda z: np.cbrt(z)
