"""Numba options shared by every compiled kernel.

fastmath without ``nnan``/``ninf``: reassociation and contraction change results by ~1e-15
(PERFORMANCE-NOTES.md) while inf and NaN stay visible to the divergence detector.
``error_model="numpy"`` drops the divide-by-zero checks that block vectorisation.
"""

FASTMATH = {"nsz", "arcp", "contract", "reassoc"}
JIT = dict(cache=True, nogil=True, error_model="numpy", fastmath=FASTMATH)
