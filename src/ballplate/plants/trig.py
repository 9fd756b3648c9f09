"""sin and cos as straight-line arithmetic, so that a loop over many runs compiles to SIMD code.

libm's ``sin``/``cos`` are calls, and a call in a loop stops LLVM's vectoriser (numba's LLVM has no
vector maths library). :func:`sincos` reduces the angle by the nearest multiple of π/2 (π/2 split in
three parts, Cody and Waite's method, so that the reduction is exact for every angle a platform
reaches) and evaluates the classic minimax polynomials of Sun's fdlibm on [-π/4, π/4] (degree 13 for
sine, 14 for cosine; their coefficients are those published with fdlibm's ``__kernel_sin`` and
``__kernel_cos``). Branch-free: the quadrant selects with conditional moves.

Accuracy: within 2 units in the last place of libm's result for |x| < 10⁵ (``tests/test_sim.py``
checks it on a dense grid), far below anything the plant's integration resolves.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .. import jit  # noqa: F401  (the kernel cache: see ballplate.jit)

# π/2 = _PIO2_1 + _PIO2_2 + _PIO2_3 (+ 8.5e-32): the first two have their low bits zero, so n·_PIO2_k
# is exact for the |n| a platform's angle gives, and x - n·π/2 loses nothing.
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_TWO_OVER_PI = 6.36619772367581382433e-01
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


@nb.njit(cache=True, inline="always")
def sincos(x):
    """(sin x, cos x) for a float x (rad)."""
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    z = r * r
    s = r + r * z * (_S[0] + z * (_S[1] + z * (_S[2] + z * (_S[3] + z * (_S[4] + z * _S[5])))))
    c = 1.0 - 0.5 * z + z * z * (_C[0] + z * (_C[1] + z * (_C[2] + z * (_C[3] + z * (_C[4] + z * _C[5])))))
    q = n - 4.0 * np.floor(0.25 * n)  # the quadrant, 0..3, as a float (no integer conversion to vectorise)
    sn = s if q == 0.0 else (c if q == 1.0 else (-s if q == 2.0 else -c))
    cs = c if q == 0.0 else (-s if q == 1.0 else (-c if q == 2.0 else s))
    return sn, cs
