"""The compiled INDI's small numerics: a fused multiply-add, a correctly rounded hypot, Python's
min / max, and the biquad banks (`mjcsd.control.indi_kernel`'s module docstring says why each is
written as it is: "Equality with the Python class").

Every kernel here calls only this file's (numba keys a cached kernel on its own file,
`mjcsd.control.indi_kernel`, "Caching"); the kernels that call these close over this file's digest.
"""

from __future__ import annotations

import math

import llvmlite.ir
import numba
from numba import types as _numba_types
from numba.extending import intrinsic as _intrinsic


@_intrinsic
def fused_multiply_add(typingctx, a, b, c):
    """a * b + c with one rounding (LLVM's llvm.fma.f64: the FMA instruction, or libm's fma),
    callable from compiled code only."""
    if not all(isinstance(v, _numba_types.Float) for v in (a, b, c)):
        return None
    signature = _numba_types.float64(_numba_types.float64, _numba_types.float64,
                                     _numba_types.float64)

    def codegen(context, builder, sig, args):  # (numba casts the arguments to float64 first)
        double = llvmlite.ir.DoubleType()
        function = builder.module.declare_intrinsic(
            "llvm.fma", [double], fnty=llvmlite.ir.FunctionType(double, [double, double, double]))
        return builder.call(function, args)

    return signature, codegen



@numba.njit(cache=True)
def hypot(x, y):
    """sqrt(x^2 + y^2), without overflow and (nearly always) correctly rounded: Python's
    `math.hypot` to the bit in the tests (Borges 2019, `mjcsd.control.indi_kernel`'s module docstring).

    The root of fma(x, x, y^2), then one Newton-like step h - (h^2 - x^2 - y^2) / (2 h) with the
    residual formed exactly by fused multiply-adds; the arguments are first scaled by a power of
    two (exact) to put the larger in [0.5, 1).  inf if either is infinite, else NaN if either is.
    """
    x, y = abs(x), abs(y)
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if x < y:
        x, y = y, x
    if y == 0.0:
        return x
    unscale = 1.0
    if x < 1e-300:  # so tiny that 1 / x would overflow: bring it up first (exactly)
        x, y, unscale = x * 2.0**600, y * 2.0**600, 2.0**-600
    scale = math.ldexp(1.0, -math.frexp(x)[1])
    x, y = x * scale, y * scale
    h = math.sqrt(fused_multiply_add(x, x, y * y))
    h_squared, x_squared = h * h, x * x
    residual = (fused_multiply_add(-y, y, h_squared - x_squared) + fused_multiply_add(h, h, -h_squared)
                - fused_multiply_add(x, x, -x_squared))  # h^2 - x^2 - y^2
    return (h - residual / (2.0 * h)) / scale * unscale


@numba.njit(cache=True)
def _py_min(a, b):
    """Python's min(a, b): `a` unless `b < a` (so NaN handling and ties are the same)."""
    return b if b < a else a


@numba.njit(cache=True)
def _py_max(a, b):
    """Python's max(a, b): `a` unless `b > a`."""
    return b if b > a else a


@numba.njit(cache=True)
def _min_of(values, n):
    """Python's min(values[:n])."""
    smallest = values[0]
    for i in range(1, n):
        smallest = _py_min(smallest, values[i])
    return smallest


@numba.njit(cache=True)
def _max_of(values, n):
    """Python's max(values[:n])."""
    largest = values[0]
    for i in range(1, n):
        largest = _py_max(largest, values[i])
    return largest


@numba.njit(cache=True)
def _biquad_settle(coefficients, bank, x):
    """Steady state of unit-DC-gain biquads at the constant inputs `x` (output = x).

    `coefficients` = (b0, b1, b2, a1, a2); `bank` holds s1 of each channel, then s2."""
    b1, b2, a1, a2 = coefficients[1], coefficients[2], coefficients[3], coefficients[4]
    n = x.size
    for i in range(n):
        bank[n + i] = (b2 - a2) * x[i]
        bank[i] = (b1 - a1) * x[i] + bank[n + i]


@numba.njit(cache=True)
def _biquad_step(coefficients, bank, x, y):
    """One sample of each channel through its biquad (transposed direct form II): y from x."""
    b0, b1, b2 = coefficients[0], coefficients[1], coefficients[2]
    a1, a2 = coefficients[3], coefficients[4]
    n = x.size
    for i in range(n):
        v = x[i]
        out = b0 * v + bank[i]
        bank[i] = b1 * v - a1 * out + bank[n + i]
        bank[n + i] = b2 * v - a2 * out
        y[i] = out
