"""Numba options shared by every compiled kernel.

fastmath without ``nnan``/``ninf``: reassociation and contraction change results by ~1e-15
(PERFORMANCE-NOTES.md) while inf and NaN stay visible to the divergence detector.
``error_model="numpy"`` drops the divide-by-zero checks that block vectorisation.
"""

FASTMATH = {"nsz", "arcp", "contract", "reassoc"}
JIT = dict(cache=True, nogil=True, error_model="numpy", fastmath=FASTMATH)

#: For kernels that allocate nothing (all arrays come in from the caller): no Numba runtime,
#: so no reference counting. With it, every array handed to an inlined helper inside a
#: branchy loop kept an atomic incref/decref pair, which made the controller six times
#: slower (docs/performance.md). ``_nrt`` is Numba's own target option for this.
KERNEL = {**JIT, "_nrt": False}
