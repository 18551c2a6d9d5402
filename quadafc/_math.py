"""A branch-free sin/cos pair for the compiled loop.

The pip build of llvmlite has no vector math library, so each libm ``sin``/``cos`` is an
opaque call and the plant needs about thirty of them per step (docs/performance.md).
``sincos`` does one Cody-Waite range reduction by pi/2 and the fdlibm minimax kernels on
[-pi/4, pi/4] (Sun Microsystems' fdlibm ``__kernel_sin``/``__kernel_cos`` coefficients), then
selects the quadrant without branches. tests/test_math.py checks it against NumPy.
"""

from __future__ import annotations

import numpy as np

from quadafc._jit import kernel

# Own flags, no reassociation: "reassoc" could fold the three-part reduction x - n*c1 - n*c2
# into x - n*(c1 + c2) and lose the bits it exists to keep. Inlined callers keep these flags.
_FLAGS = {"nsz", "contract"}

_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # next 33 bits
_PIO2_3 = 2.02226624871116645580e-21  # the rest
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@kernel(fastmath=_FLAGS)
def sincos(x):
    """Return ``(sin(x), cos(x))``; within a few ulp for |x| < 1e6, NaN for non-finite x."""
    n = np.rint(x * _INV_PIO2)  # float: Python round() would give an int64 and wrap on inf
    r = x - n * _PIO2_1
    r = r - n * _PIO2_2
    r = r - n * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    # Quadrant q = n mod 4: (s, c), (c, -s), (-s, -c), (-c, s). Non-finite n gives NaN in r.
    q = int(n) & 3 if abs(n) < 4.0e15 else 0
    swap = q & 1
    sv = c if swap else s
    cv = s if swap else c
    ss = -1.0 if q & 2 else 1.0
    cc = -1.0 if (q + 1) & 2 else 1.0
    return ss * sv, cc * cv
