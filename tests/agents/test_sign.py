"""The compiled cube root (agents/sign.py ``_cbrt``) is glibc's ``cbrt``, bit for bit.

The kernel's results are pinned in tests/data/kernel_reference.npz; they were made with
libm's ``cbrt`` called from numba, so the inlined copy must return exactly what libm
returns for every input, the special values and subnormals included.
"""

from __future__ import annotations

import ctypes
import ctypes.util

import numpy as np
import pytest
from numba import njit

from zenform.agents.sign import cbrt, sig


@njit
def _compiled_cbrt(a, out):
    for i in range(a.shape[0]):
        out[i] = cbrt(a[i])


@njit
def _numba_libm_cbrt(a, out):
    for i in range(a.shape[0]):
        out[i] = np.cbrt(a[i])        # numba lowers a scalar np.cbrt to libm's cbrt


def _inputs() -> np.ndarray:
    rng = np.random.default_rng(7)
    wide = rng.standard_normal(200_000) * 10.0 ** rng.integers(-300, 300, 200_000)
    special = [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -5e-324, 2.2250738585072014e-308,
               -2.2250738585072014e-308, 1.7976931348623157e308, 1.0, -1.0, 8.0, 27.0, 0.125]
    return np.concatenate([wide, rng.standard_normal(20_000) * 1e-310,       # subnormal
                           rng.uniform(-1e-3, 1e-3, 100_000),                # the errors near 0
                           rng.uniform(-10, 10, 100_000), special])


def _same_bits(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))


def test_compiled_cbrt_is_libm_cbrt_bit_for_bit():
    a = _inputs()
    got, want = np.empty_like(a), np.empty_like(a)
    _compiled_cbrt(a, got)
    _numba_libm_cbrt(a, want)
    bad = ~_same_bits(got, want)
    assert not bad.any(), f"{bad.sum()} differ, e.g. cbrt({a[bad][0]!r})"


def test_libm_through_ctypes_agrees_on_a_sample():
    """The same check against libm called directly (not through numba)."""
    name = ctypes.util.find_library("m")
    if name is None:
        pytest.skip("no libm to load")
    libm = ctypes.CDLL(name)
    libm.cbrt.restype, libm.cbrt.argtypes = ctypes.c_double, [ctypes.c_double]
    a = _inputs()[::50]
    got = np.empty_like(a)
    _compiled_cbrt(a, got)
    want = np.array([libm.cbrt(float(x)) for x in a])
    assert _same_bits(got, want).all()


def test_cbrt_is_the_inverse_of_cubing_to_a_few_ulp():
    a = np.random.default_rng(3).uniform(-1e6, 1e6, 10_000)
    got = np.empty_like(a)
    _compiled_cbrt(a, got)
    np.testing.assert_allclose(got ** 3, a, rtol=8 * np.finfo(float).eps)   # cubing multiplies the error by 3


def test_sig_one_third_uses_it_on_scalars_and_arrays():
    @njit
    def compiled_sig(z):
        return sig(z, 1.0 / 3.0)
    z = np.array([-8.0, -1e-9, 0.0, 2.0])
    assert [compiled_sig(float(x)) for x in z] == pytest.approx(list(sig(z, 1.0 / 3.0)), rel=1e-15)
