"""A controller exported as C, run inside quadafc's loop (software in the loop).

``scheme = "c"`` with ``[controller] library = "DIR"`` (a folder ``quadafc export-c``
wrote) builds the folder's C files with the system C compiler into a shared library
(``cc -std=c99 -O2 -fPIC -shared``; cached by the SHA-256 of the sources, the compiler
and the flags) and runs its step at every control sample, from the compiled loop itself:
:func:`c_step` is one ``@njit`` function whose call of the library is an LLVM indirect call
through the function's address (an intrinsic), so it never leaves nopython mode, and the
loop that calls it is compiled once and kept in the disk cache for every C library.

The address lives in the first parameter slot (``p[0]``; the library's own parameter
table follows), so it is computed by the process that runs the loop
(:meth:`CLibraryController.params`); the controller pickles as its folder, and a worker
process loads the library for itself. The parameters and the initial state are the ones
baked into the library (``NAME_default_params``, ``NAME_initial_state``): what would fly,
not what the scenario would have given.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np

from quadafc._jit import cache_root, kernel, lazy_intrinsic
from quadafc.errors import ConfigError
from quadafc.records import N_MEAS, N_REF

__all__ = ["CFLAGS", "EXPORT_FILE", "LIBRARY_FORMAT", "CLibraryController", "build_shared",
           "c_compiler", "c_step"]  # fmt: skip

#: The file an export folder describes itself in, and its format tag: written by
#: quadafc.export.c_library, read here
EXPORT_FILE = "export.json"
LIBRARY_FORMAT = "quadafc-c-library"
#: How the loop's shared library is built (strict ISO C: no fused multiply-add contraction)
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")
_LOCK = threading.Lock()
_LOADED: dict[str, ctypes.CDLL] = {}  # shared library path -> handle (kept: never unloaded)


def c_compiler() -> str:
    """The C compiler: ``$CC``, else ``cc``, else ``gcc``; a ConfigError when none exists."""
    for cand in (os.environ.get("CC", ""), "cc", "gcc"):
        if cand and shutil.which(shlex.split(cand)[0]):
            return cand
    raise ConfigError("CC", os.environ.get("CC", ""), "a C compiler on PATH (cc or gcc)")


@lazy_intrinsic
def _call_sil() -> Any:
    """``_call_sil(address, p, x, meas, ref, u)``: call the C function at ``address`` as
    ``void f(const double *p, double *x, const double *meas, const double *ref, double *u)``
    on the five arrays' data."""
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    def _call_sil(typingctx, address, p, x, meas, ref, u):  # type: ignore[no-untyped-def]
        arrays = (p, x, meas, ref, u)
        if not isinstance(address, types.Integer):
            return None
        if not all(isinstance(a, types.Array) and a.ndim == 1 and a.dtype == types.float64
                   for a in arrays):  # fmt: skip
            return None

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            ptrs = [context.make_array(t)(context, builder, v).data
                    for t, v in zip(signature.args[1:], args[1:], strict=True)]  # fmt: skip
            dbl = ir.DoubleType().as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [dbl] * 5)
            fn = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(fn, ptrs)
            return context.get_dummy_value()

        return types.void(address, *arrays), codegen

    return intrinsic(_call_sil)


@kernel
def c_step(p, x, meas, ref, u):
    """The compiled-controller step of every C library: ``p[0]`` is the address of the
    library's ``NAME_sil``, ``p[1:]`` its parameters."""
    _call_sil(np.int64(p[0]), p[1:], x, meas, ref, u)


def _read_export(folder: Path) -> dict[str, Any]:
    path = folder / EXPORT_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(
            "controller.library",
            str(folder),
            f"a folder written by quadafc export-c (no {EXPORT_FILE})",
        ) from None
    except (OSError, ValueError) as e:
        raise ConfigError("controller.library", str(folder),
                          f"a readable {EXPORT_FILE} ({e})") from None  # fmt: skip
    if not isinstance(data, dict) or data.get("format") != LIBRARY_FORMAT:
        raise ConfigError("controller.library", str(folder),
                          f"a folder written by quadafc export-c ({EXPORT_FILE} format "
                          f"{LIBRARY_FORMAT!r})")  # fmt: skip
    if data.get("n_meas") != N_MEAS or data.get("n_ref") != N_REF:
        sizes = f"{data.get('n_meas')} and {data.get('n_ref')}"
        raise ConfigError("controller.library", str(folder),
                          f"a library for records of {N_MEAS} and {N_REF} slots (it has "
                          f"{sizes}: export it again)")  # fmt: skip
    return data


def build_shared(folder: str | Path, sources: list[str], compiler: str | None = None) -> Path:
    """The shared library of C ``sources`` (paths under ``folder``), built once and
    cached by the SHA-256 of the sources, the compiler and :data:`CFLAGS`."""
    folder = Path(folder)
    cc = compiler or c_compiler()
    digest = hashlib.sha256(f"{cc}\0{' '.join(CFLAGS)}\0".encode())
    for rel in sorted(set(sources) | {p.name for p in folder.glob("*.h")}):
        digest.update(rel.encode() + b"\0" + (folder / rel).read_bytes())
    out_dir = cache_root() / "c"
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"lib-{digest.hexdigest()[:24]}.so"
    if out.exists():
        return out
    fd, tmp = tempfile.mkstemp(dir=out_dir, suffix=".so.tmp")
    os.close(fd)
    cmd = [*shlex.split(cc), *CFLAGS, "-o", tmp, *(str(folder / s) for s in sources), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        Path(tmp).unlink(missing_ok=True)
        first = (r.stderr.strip().splitlines() or ["(no message)"])[0]
        raise ConfigError("controller.library", str(folder),
                          f"C sources that {cc} compiles ({first})")  # fmt: skip
    os.replace(tmp, out)
    return out


class CLibraryController:
    """The controller of an exported C library (``quadafc export-c``), run in the loop.

    Parameters
    ----------
    library : str or Path
        The folder ``quadafc export-c`` wrote.
    compiler : str, optional
        The C compiler (default ``$CC``, ``cc`` or ``gcc``).
    """

    needs_accel: bool = True
    probes: dict[str, int] = {}  # noqa: RUF012 (read-only default)
    inertia_probes: tuple[str, ...] = ()
    step = staticmethod(c_step)
    kernel_name = "c_library"  # one step for every library: one compiled loop

    def __init__(self, library: str | Path, compiler: str | None = None) -> None:
        if not isinstance(library, str | os.PathLike):
            raise ConfigError("controller.library", library, "the path of an export-c folder")
        self.folder = Path(library).resolve()
        self.compiler = compiler
        self.info = _read_export(self.folder)
        self.c_name: str = self.info["name"]
        self.real: str = self.info["real"]
        self.needs_accel = bool(self.info.get("needs_accel", True))
        self.probes = {str(k): int(v) for k, v in dict(self.info.get("probes") or {}).items()}
        self.inertia_probes = tuple(self.info.get("inertia_probes") or ())
        self._so = build_shared(self.folder, list(self.info["sources"]), compiler)
        with _LOCK:
            lib = _LOADED.get(str(self._so))
            if lib is None:
                lib = _LOADED[str(self._so)] = ctypes.CDLL(str(self._so))
        self._lib = lib
        self._address = ctypes.cast(getattr(lib, f"{self.c_name}_sil"), ctypes.c_void_p).value
        ctype = ctypes.c_float if self.real == "float" else ctypes.c_double
        n_p, n_x = int(self.info["n_param"]), int(self.info["n_state"])
        self._p = np.array((ctype * max(n_p, 1)).in_dll(lib, f"{self.c_name}_default_params"),
                           dtype=np.float64)[:n_p]  # fmt: skip
        self._x0 = np.array((ctype * max(n_x, 1)).in_dll(lib, f"{self.c_name}_initial_state"),
                            dtype=np.float64)[:n_x]  # fmt: skip

    @property
    def name(self) -> str:
        return f"c:{self.info.get('scheme', self.c_name)}" + (
            " (float)" if self.real == "float" else ""
        )

    def params(self, scenario: Any) -> np.ndarray:
        """``[address of NAME_sil, *the library's parameters]`` (this process's address)."""
        return np.concatenate([[float(self._address or 0)], self._p])

    def init_state(self, scenario: Any) -> np.ndarray:
        return self._x0.copy()

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return (CLibraryController, (str(self.folder), self.compiler))

    def __repr__(self) -> str:
        return f"CLibraryController({str(self.folder)!r})"
