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
def sig(z, r):
    """``sig(z)^r = |z|^r sgn(z)`` (Notation, Section 2).

    The paper's exponents have exact fast forms: ``r = 3`` is ``z^3`` and ``r = 1/3`` is
    ``cbrt(z)`` (a general ``pow`` costs several times more in the hot loop).
    """
    if r == 3.0:
        return z * z * z
    if abs(r - ONE_THIRD) < 1e-15:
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
_CBRT_FACTOR = (1.0 / SQR_CBRT2, 1.0 / CBRT2, 1.0, CBRT2, SQR_CBRT2)


@register_jitable
def _cbrt(x):
    """glibc 2.36's ``cbrt`` (sysdeps/ieee754/dbl-64/s_cbrt.c), operation for operation.

    ``frexp`` and ``ldexp`` become exponent-field arithmetic, so the whole function
    inlines: in the kernel's loop glibc's call, with its own calls to ``frexp`` and
    ``scalbn``, was a fifth of the time. tests/agents/test_sign.py checks every result
    against ``np.cbrt`` (this machine's libm) bit for bit.
    """
    bits = _bits(x)
    field = (bits >> 52) & 0x7FF
    mant = bits & 0xFFFFFFFFFFFFF
    if field == 0x7FF or (field == 0 and mant == 0):
        return x + x                                   # NaN, +-inf, +-0
    shift = 0
    if field == 0:                                     # subnormal: scale by 2^54 first
        a = _from_bits(bits & 0x7FFFFFFFFFFFFFFF) * 18014398509481984.0
        bits = _bits(a)
        field = (bits >> 52) & 0x7FF
        mant = bits & 0xFFFFFFFFFFFFF
        shift = 54
    xe = field - 1022 - shift                          # frexp: |x| = xm 2^xe, xm in [0.5, 1)
    xm = _from_bits(mant | (1022 << 52))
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
    ym = u * (t2 + 2.0 * xm) / (2.0 * t2 + xm) * _CBRT_FACTOR[2 + xe - 3 * e3]
    if not x > 0.0:
        ym = -ym
    return ym * _from_bits((e3 + 1023) << 52)          # ldexp(ym, e3), exact: 2^e3 is normal


@overload(cbrt)
def _cbrt_overload(z):
    if isinstance(z, types.Float):
        return lambda z: _cbrt(z)
    return lambda z: np.cbrt(z)
