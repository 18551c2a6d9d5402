"""Compiled kernels: declared lazily, compiled only inside generated, disk-cached modules.

Every numerical kernel of the package is a plain Python function decorated with
:func:`kernel`. Importing quadafc imports no Numba: a decorated function is a
:class:`LazyKernel` placeholder until :func:`materialize` turns every placeholder into a
Numba dispatcher (once per process, when the first simulation or kernel call needs it).

Package kernels are never disk-cached by themselves. Numba keys its cache by each
function's own file, so a loop that inlines a kernel from another file would silently keep
stale code after that file changes. Instead, the functions Python actually calls (the
time loop of a scheme, a batch helper) live in small generated modules
(:mod:`quadafc._codegen`) whose file name carries a hash of the sources of every module
they compile in; they are the ones cached. Editing a block recompiles exactly the
generated modules that include it.

fastmath without ``nnan``/``ninf``: reassociation and contraction change results by ~1e-15
while inf and NaN stay visible to the divergence detector. ``error_model="numpy"`` drops
the divide-by-zero checks that block vectorisation.
"""

from __future__ import annotations

import functools
import sys
import threading
from collections.abc import Callable
from typing import Any

FASTMATH = {"nsz", "arcp", "contract", "reassoc"}
JIT: dict[str, Any] = dict(nogil=True, error_model="numpy", fastmath=FASTMATH)

#: For kernels that allocate nothing (all arrays come in from the caller): no Numba runtime,
#: so no reference counting. With it, every array handed to an inlined helper inside a
#: branchy loop kept an atomic incref/decref pair, which made the controller six times
#: slower (docs/performance.md). ``_nrt`` is Numba's own target option for this.
KERNEL: dict[str, Any] = {**JIT, "_nrt": False}

_LAZY: list[LazyKernel] = []
_LOCK = threading.RLock()
_DONE = False

__all__ = ["JIT", "KERNEL", "LazyKernel", "kernel", "materialize"]


class LazyKernel:
    """A kernel before Numba has seen it.

    Inside compiled code it is replaced by its dispatcher (:func:`materialize` rebinds the
    module global). Called from Python, it runs through a generated, disk-cached entry
    module, so a second process loads the machine code instead of compiling it again.
    """

    def __init__(self, fn: Callable, options: dict[str, Any]) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.options = options
        self.dispatcher: Any = None
        self._entry: Any = None

    def __call__(self, *args: Any) -> Any:
        if self._entry is None:
            from quadafc._codegen import entry_point

            self._entry = entry_point(self)
        return self._entry(*args)

    def __repr__(self) -> str:
        return f"<quadafc kernel {self.py_func.__module__}.{self.py_func.__qualname__}>"


def kernel(fn: Callable | None = None, *, nrt: bool = False, **options: Any) -> Any:
    """Declare a compiled kernel. ``nrt=True`` for kernels that allocate arrays."""

    def wrap(f: Callable) -> LazyKernel:
        opts = {**(JIT if nrt else KERNEL), **options}
        lk = LazyKernel(f, opts)
        with _LOCK:
            _LAZY.append(lk)
            if _DONE:  # declared after materialize (a module imported later)
                _bind(lk)
        return lk

    return wrap(fn) if fn is not None else wrap


def _bind(lk: LazyKernel) -> None:
    import numba

    lk.dispatcher = numba.njit(**lk.options)(lk.py_func)
    mod = sys.modules[lk.py_func.__module__]
    if getattr(mod, lk.py_func.__name__, None) is lk:
        setattr(mod, lk.py_func.__name__, lk.dispatcher)


def _register_type() -> None:
    """Let Numba type a LazyKernel still held by a module loaded before materialize (a
    user's module that imported a block early) as the dispatcher it stands for."""
    from numba.core.typing.typeof import typeof_impl

    @typeof_impl.register(LazyKernel)
    def _typeof_lazy(val: LazyKernel, c: Any) -> Any:
        return typeof_impl(val.dispatcher, c)


def materialize(*extra_modules: Any) -> None:
    """Turn every :class:`LazyKernel` into a Numba dispatcher and rebind module globals.

    Globals that other modules imported by name (``from quadafc.model.dynamics import
    _derivative``) are rebound too, in every loaded quadafc module and in ``extra_modules``
    (a user's controller module), so compiled code only ever sees dispatchers.
    """
    global _DONE
    with _LOCK:
        if not _DONE:
            for lk in _LAZY:
                _bind(lk)
            _register_type()
            _DONE = True
        mods = [m for n, m in list(sys.modules.items()) if n.split(".")[0] == "quadafc"]
        for m in (*mods, *extra_modules):
            d = getattr(m, "__dict__", None)
            if not d:
                continue
            for name, value in list(d.items()):
                if isinstance(value, LazyKernel):
                    d[name] = value.dispatcher
