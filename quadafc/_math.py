"""Branch-free sin/cos and log for the compiled loop.

The pip build of llvmlite has no vector math library, so each libm ``sin``/``cos`` is an
opaque call and the plant needs about thirty of them per step (docs/performance.md).
``sincos`` does one Cody-Waite range reduction by pi/2 and the fdlibm minimax kernels on
[-pi/4, pi/4] (Sun Microsystems' fdlibm ``__kernel_sin``/``__kernel_cos`` coefficients), then
selects the quadrant without branches. ``log`` (for the Box-Muller noise, whose libm call
kept the sensor and turbulence stages out of the vectorised lane loop) is fdlibm's
``__ieee754_log`` with its range reduction done on the bits, without branches.
tests/test_math.py checks both against NumPy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadafc._jit import kernel, lazy_intrinsic

# Own flags, no reassociation: "reassoc" could fold the three-part reduction x - n*c1 - n*c2
# into x - n*(c1 + c2) and lose the bits it exists to keep. Inlined callers keep these flags.
_FLAGS = {"nsz", "contract"}
#: Inlined into every caller before LLVM optimises it: Numba compiles each function on its own
#: and links its callees afterwards, so a loop calling a kernel that the inliner then declines
#: (too large) keeps the call and its status check, and the loop over a chunk's lanes stays
#: scalar (measured: the IMU's noise, 8 lanes of Box-Muller pairs, 2.4x slower).
_INLINE = {"forceinline": True}

_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # next 33 bits
_PIO2_3 = 2.02226624871116645580e-21  # the rest
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@kernel(fastmath=_FLAGS, **_INLINE)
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


def _bitcast(name: str, src: str, dst: str) -> Any:
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    lltype = {"float64": ir.DoubleType(), "uint64": ir.IntType(64)}

    def impl(typingctx, x):  # type: ignore[no-untyped-def]
        if x != getattr(types, src):
            return None

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            return builder.bitcast(args[0], lltype[dst])

        return getattr(types, dst)(getattr(types, src)), codegen

    impl.__name__ = name
    return intrinsic(impl)


@lazy_intrinsic
def _bits() -> Any:
    """The IEEE-754 bits of a float64 as a uint64 (an LLVM bitcast: free, vectorisable)."""
    return _bitcast("_bits", "float64", "uint64")


@lazy_intrinsic
def _from_bits() -> Any:
    """The float64 whose IEEE-754 bits are the uint64 ``x``."""
    return _bitcast("_from_bits", "uint64", "float64")


@lazy_intrinsic
def sqrt() -> Any:
    """The square root of a float64 as LLVM's ``llvm.sqrt`` (correctly rounded, NaN below
    zero, as libm's). Numba lowers ``math.sqrt`` to a call of libm's ``sqrt``, which may
    set ``errno``: LLVM then cannot vectorise a loop holding it."""
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    def sqrt(typingctx, x):  # type: ignore[no-untyped-def]
        if x != types.float64:
            return None

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            fn = builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()])
            return builder.call(fn, args)

        return types.float64(types.float64), codegen

    return intrinsic(sqrt)


_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_LG1, _LG2, _LG3 = 6.666666666666735130e-01, 3.999999999940941908e-01, 2.857142874366239149e-01
_LG4, _LG5, _LG6 = 2.222219843214978396e-01, 1.818357216161805012e-01, 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
_MANT = np.uint64(0x000FFFFFFFFFFFFF)
_ONE = np.uint64(0x3FF0000000000000)
_SQRT2_ROUND = np.uint64(0x00095F6400000000)  # fdlibm's 0x95f64 in the high word
_BIT52 = np.uint64(0x0010000000000000)
_S52 = np.uint64(52)


@kernel(fastmath=_FLAGS, **_INLINE)
def log(x):
    """Natural log of a positive, normal, finite ``x`` (the only inputs it is defined for;
    zero, subnormals, infinities and NaN give wrong values, not errors), within 1 ulp.

    x = 2^k (1 + f) with sqrt(2)/2 <= 1 + f < sqrt(2) (the exponent and mantissa from the
    bits); log(1 + f) = f - f^2/2 + s (f^2/2 + R(s^2)), s = f / (2 + f), R fdlibm's
    minimax polynomial; k ln 2 in two parts."""
    hx = _bits(x)
    k = np.int64(hx >> _S52) - 1023
    m = hx & _MANT
    i = (m + _SQRT2_ROUND) & _BIT52  # set when the mantissa is >= sqrt(2): halve it
    f = _from_bits(m | (_ONE ^ i)) - 1.0
    dk = np.float64(k + np.int64(i >> _S52))
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    hfsq = 0.5 * f * f
    return dk * _LN2_HI - ((hfsq - (s * (hfsq + t1 + t2) + dk * _LN2_LO)) - f)
