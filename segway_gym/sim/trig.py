"""Sine and cosine in branch-free arithmetic, for compiled loops that should run four envs at once.

The physics functions take their ``sin`` and ``cos`` as arguments
(:mod:`segway_gym.sim.physics`). The single env hands them ``math``'s, the numpy
backend ``numpy``'s, and the numba kernels (:mod:`segway_gym.envs.planar.kernels`)
these. A call to the C library's ``sin`` is opaque to LLVM: compiled, every env's
RK4 step then makes four scalar ``sincos`` calls, which take most of its time.
These functions are plain multiply-adds, so LLVM vectorises the whole step
(four envs per AVX2 instruction): about twice as fast.

The method is the C library's own (fdlibm's): ``x = k·π/2 + r`` with
``|r| ≤ π/4`` (Cody-Waite reduction, π/2 split in three parts), then fdlibm's
minimax polynomials for sin and cos on ``r``, and the quadrant ``k mod 4``
picks and signs one of them. Rounding to the nearest integer adds and
subtracts 1.5·2^52 (no rounding call), and the quadrant's choice is arithmetic
on 0s and 1s (no branch): both are exact in floating point.

Accuracy (checked in ``tests/planar/test_physics.py``): within 2 ulp of ``math.sin``
and ``math.cos`` for ``|x| < 2^20·π/2`` (1.6 million rad, a quarter of a
million turns), or within 1e-24 at their zeros (x a multiple of π/2 to the last bit).
Beyond that the reduction loses digits, and past 2^51 it fails;
a Segway's tilt there is a diverged simulation. NaN and ±inf give NaN. The
functions also work element-wise on numpy arrays.

>>> import math
>>> abs(sin(1.0) - math.sin(1.0)) < 1e-15 and abs(cos(-4.0) - math.cos(-4.0)) < 1e-15
True
"""

from __future__ import annotations

# fdlibm's __kernel_sin and __kernel_cos coefficients (minimax on [-π/4, π/4]).
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
# π/2 in three parts (fdlibm's pio2_1, pio2_2, pio2_3): k·part is exact for |k| < 2^20.
_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e+00, 6.07710050630396597660e-11, 2.02226624871116645580e-21
_TWO_OVER_PI = 6.36619772367581382433e-01
_ROUND = 6755399441055744.0  # 1.5·2^52: (y + _ROUND) - _ROUND is y rounded to the nearest integer


def reduce(x):
    """``(m, sin r, cos r)`` for ``x = k·π/2 + r``, ``|r| ≤ π/4``; ``m`` is k mod 4 as -2, -1, 0, 1 or 2."""
    k = (x * _TWO_OVER_PI + _ROUND) - _ROUND
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    sin_r = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    cos_r = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    quarter = 0.25 * k
    return 4.0 * (quarter - ((quarter + _ROUND) - _ROUND)), sin_r, cos_r


def _pick(m, first, second, shift):
    """The quadrant's choice: ``first`` for even k, ``second`` for odd, negated where (m + shift)
    is not 0 or 1, as products of exact 0s and 1s."""
    odd = abs(m) * (2.0 - abs(m))  # 1 for m = ±1, else 0
    t = (m + shift) * (m + shift - 1.0)  # 0 where positive, 2 or 6 where negative
    return (odd * second + (1.0 - odd) * first) * (1.0 - t * (8.0 - t) / 6.0)


def sin(x):
    """sin(x), within 2 ulp of ``math.sin`` for ``|x|`` < 1.6e6 rad (see the module docstring)."""
    m, sin_r, cos_r = reduce(x)
    return _pick(m, sin_r, cos_r, 0.0)  # k mod 4 = 0, 1, 2, 3: sin r, cos r, -sin r, -cos r


def cos(x):
    """cos(x), within 2 ulp of ``math.cos`` for ``|x|`` < 1.6e6 rad (see the module docstring)."""
    m, sin_r, cos_r = reduce(x)
    return _pick(m, cos_r, sin_r, 1.0)  # k mod 4 = 0, 1, 2, 3: cos r, -sin r, -cos r, sin r
