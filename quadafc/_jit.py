"""Compiled kernels: declared lazily, compiled only inside generated, disk-cached modules.

Every numerical kernel of the package is a plain Python function decorated with
:func:`kernel`. Importing quadafc imports no Numba: a decorated function is a
:class:`LazyKernel` placeholder until :func:`materialize` turns every placeholder into a
Numba dispatcher (once per process, when the first simulation or kernel call needs it).

Package kernels are never disk-cached by themselves. Numba keys its cache by each
function's own file, so a loop that inlines a kernel from another file would silently keep
stale code after that file changes. Instead, the functions Python actually calls (the
time loop of a scheme, a batch helper) live in small generated modules
(below) whose file name carries a hash of the sources of every module
they compile in; they are the ones cached. Editing a block recompiles exactly the
generated modules that include it.

fastmath without ``nnan``/``ninf``: reassociation and contraction change results by ~1e-15
while inf and NaN stay visible to the divergence detector. ``error_model="numpy"`` drops
the divide-by-zero checks that block vectorisation.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import inspect
import linecache
import os
import re
import sys
import tempfile
import threading
import types
from collections.abc import Callable, Iterable
from pathlib import Path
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

__all__ = [
    "JIT",
    "KERNEL",
    "LANE_CALL",
    "LANE_VIEW",
    "PER_LANE",
    "LazyIntrinsic",
    "LazyKernel",
    "cache_root",
    "compile_for",
    "dependencies",
    "entry_point",
    "kernel",
    "lanes_assume",
    "lazy_intrinsic",
    "load_module",
    "materialize",
    "same_in_every_lane",
]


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
            self._entry = entry_point(self)
        return self._entry(*args)

    def __repr__(self) -> str:
        return f"<quadafc kernel {self.py_func.__module__}.{self.py_func.__qualname__}>"


class LazyIntrinsic:
    """A Numba intrinsic made at :func:`materialize` (importing quadafc must not import
    Numba): ``build()`` imports Numba and returns the ``numba.extending.intrinsic``."""

    def __init__(self, build: Callable[[], Any]) -> None:
        self.build = build
        self.value: Any = None
        self.__name__ = build.__name__
        self.__module__ = build.__module__
        self.__doc__ = build.__doc__

    def __repr__(self) -> str:
        return f"<quadafc intrinsic {self.__module__}.{self.__name__}>"


_INTRINSICS: list[LazyIntrinsic] = []


def lazy_intrinsic(build: Callable[[], Any]) -> LazyIntrinsic:
    """Declare a Numba intrinsic built at :func:`materialize` from ``build()``."""
    li = LazyIntrinsic(build)
    with _LOCK:
        _INTRINSICS.append(li)
        if _DONE:
            _bind_intrinsic(li)
    return li


def _bind_intrinsic(li: LazyIntrinsic) -> None:
    li.value = li.build()
    mod = sys.modules[li.__module__]
    if getattr(mod, li.__name__, None) is li:
        setattr(mod, li.__name__, li.value)


#: Attribute of a kernel's Python function that :func:`kernel`'s ``lane_call`` sets.
LANE_CALL = "_quadafc_lane_call"
#: Attribute set by ``lanes=False``: the lane rewrite refuses the kernel.
PER_LANE = "_quadafc_per_lane"
#: Attribute set by ``lane_view=True``: the lane rewrite calls the kernel as it is, per lane.
LANE_VIEW = "_quadafc_lane_view"


def kernel(
    fn: Callable | None = None,
    *,
    nrt: bool = False,
    lane_call: bool = False,
    lanes: bool = True,
    lane_view: bool = False,
    **options: Any,
) -> Any:
    """Declare a compiled kernel. ``nrt=True`` for kernels that allocate arrays.

    ``lanes=False``: the lane rewrite (:mod:`quadafc.sim._lanify`) refuses a step that
    calls this kernel, so the lane kernel calls that step per lane: for a kernel whose
    data-dependent shortcuts make it faster per lane than any lane layout measured.

    ``lane_call=True``: in the lane kernel, keep this kernel's rewrite a function that its
    callers call (inlined by LLVM) instead of splicing its text into every caller
    (:mod:`quadafc.sim._inline`). For a large kernel called from several places (the fuzzy
    inferences, once per loop): spliced, the fuzzy schemes' lane controller was thousands
    of lines, which Numba compiles in time that grows faster than its length.

    ``lane_view=True``: in the lane kernel, call this kernel itself once per lane, its
    array arguments strided views of the lane's rows (``Z[o * W + l :: W]``): for a kernel
    whose rewrite unrolls into more code than Numba compiles in reasonable time (the EKF's
    15 x 15 covariance: more than ten minutes) and whose arithmetic would not vectorise
    across lanes anyway."""

    def wrap(f: Callable) -> LazyKernel:
        if lane_call:
            setattr(f, LANE_CALL, True)
        if not lanes:
            setattr(f, PER_LANE, True)
        if lane_view:
            setattr(f, LANE_VIEW, True)
        opts = {**(JIT if nrt else KERNEL), **options}
        lk = LazyKernel(f, opts)
        with _LOCK:
            _LAZY.append(lk)
            if _DONE:  # declared after materialize (a module imported later)
                _bind(lk)
        return lk

    return wrap(fn) if fn is not None else wrap


@kernel
def same_in_every_lane(x):
    """``x`` itself. Marks a value every lane of a batch shares (a layout offset the batch
    fixes, such as the delay lines' stride): the lane rewrite (:mod:`quadafc.sim._lanify`)
    reads it from lane 0, so the rows it indexes are the same in every lane and the accesses
    stay contiguous (vectorisable). Only for values that are equal in every lane."""
    return x


@kernel
def lanes_assume(cond):
    """``cond`` itself. Marks the fast branch of ``if lanes_assume(cond): ... else: ...``:
    the lane rewrite (:mod:`quadafc.sim._lanify`) keeps only that branch, so a general
    fallback in the ``else`` (one that keeps loops LLVM cannot vectorise) is compiled for
    the scalar loop only. The controller then says, with ``lanes_ready(params)``, whether
    ``cond`` holds in every lane of a batch; when it does not, the lane kernel calls the
    controller's scalar step per lane."""
    return cond


@functools.cache
def _entry_class(base: type) -> type:
    """A dispatcher class whose calls from Python go through the kernel's disk-cached entry
    module (compiled code calls the dispatcher itself, as ever)."""

    class EntryDispatcher(base):  # type: ignore[misc, valid-type]
        def __call__(self, *args: Any, **kwargs: Any) -> Any:
            lk = self.__dict__.get("_quadafc_kernel")
            if lk is None or kwargs:
                return super().__call__(*args, **kwargs)
            return lk(*args)

    EntryDispatcher.__name__ = EntryDispatcher.__qualname__ = base.__name__
    return EntryDispatcher


def _bind(lk: LazyKernel) -> None:
    import numba

    disp = numba.njit(**lk.options)(lk.py_func)
    # materialize() puts the dispatcher in the module globals, where compiled callers need
    # it; a Python caller reaching it there (disturbances.evaluate, the Python engine's
    # batch kernels) would compile it afresh in every process (measured: ~1 s of a short
    # `quadafc run`, ~1 s of `quadafc study`). Its class routes those calls to the cached
    # entry instead.
    disp.__class__ = _entry_class(type(disp))
    disp.__dict__["_quadafc_kernel"] = lk
    lk.dispatcher = disp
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
            for li in _INTRINSICS:
                _bind_intrinsic(li)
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
                elif isinstance(value, LazyIntrinsic):
                    d[name] = value.value


# -- generated, disk-cached modules -------------------------------------------------------
# Generated, disk-cached modules: the only place compiled code is cached.
#
# A generated module is a small Python file written under the cache folder
# (``$QUADAFC_CACHE_DIR``, else ``$XDG_CACHE_HOME/quadafc``, else ``~/.cache/quadafc``) in
# ``kernels/``. Its name ends in a key: a hash of its own text, of the source files of every
# module it compiles in (followed transitively through their globals, within quadafc and the
# user's own package), and of the Python and Numba versions. Numba caches the module's
# ``cache=True`` functions next to it, so:
#
# - a second process with the same sources loads machine code instead of compiling;
# - an edit to any file a kernel composes gives a new key, hence a fresh compile: stale
#   inlined code can never run (Numba alone keys by each function's own file);
# - an edit elsewhere (the CLI, another block) recompiles nothing.
#
# Functions defined where no file can be imported from (``__main__``, a notebook cell) run
# from an in-memory module instead: correct, but compiled again in each process.

_LOADED: dict[str, types.ModuleType] = {}
_BY_SOURCE: dict[tuple, types.ModuleType] = {}


def cache_root() -> Path:
    """The folder generated modules and their compiled code live in."""
    base = os.environ.get("QUADAFC_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "quadafc",
    )
    return Path(base)


def _stamp(mod: types.ModuleType) -> tuple[str, int]:
    f = getattr(mod, "__file__", None) or ""
    try:
        return f, os.stat(f).st_mtime_ns
    except OSError:
        return f, 0


def _kernels_dir() -> Path | None:
    user = getattr(os, "getuid", lambda: "user")()
    for base in (cache_root(), Path(tempfile.gettempdir()) / f"quadafc-{user}"):
        path = base / "kernels"
        try:
            path.mkdir(parents=True, exist_ok=True)
            probe = path / f".probe-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
            return path
        except OSError:
            continue
    return None


def _module_of(value: Any) -> types.ModuleType | None:
    if isinstance(value, types.ModuleType):
        return value
    target = getattr(value, "py_func", value)
    name = getattr(target, "__module__", None)
    return sys.modules.get(name) if isinstance(name, str) else None


@functools.cache
def _installed_dirs() -> tuple[Path, ...]:
    """The standard library's and site-packages' folders: code there is not the user's
    (its version is in the key through the toolchain versions instead)."""
    import sysconfig

    out = set()
    for key in ("stdlib", "platstdlib", "purelib", "platlib"):
        p = sysconfig.get_paths().get(key)
        if p:
            out.add(Path(p).resolve())
    return tuple(out)


def _followed(mod: types.ModuleType) -> bool:
    f = getattr(mod, "__file__", None)
    if not f or not f.endswith(".py"):
        return False
    if mod.__name__.split(".")[0] in ("quadafc", "quadafc_generated"):
        return True
    p = Path(f).resolve()
    return not any(p.is_relative_to(d) for d in _installed_dirs())


def dependencies(roots: Iterable[types.ModuleType], packages: Iterable[str] = ()) -> list[Path]:
    """Source files of ``roots`` and of every module reachable from their globals: through
    each function, class or dispatcher bound there (its defining module) and each plain
    module bound there, transitively, among quadafc's modules and any not installed in the
    standard library or site-packages (a user's own modules, wherever they live). A package
    bound as a module (``import quadafc as qa``) is not followed: its globals list whatever
    submodules happen to be imported, which would make the key depend on import order."""
    del packages  # kept for callers; every non-installed module is followed now
    seen: dict[str, Path] = {}
    stack = list(roots)
    while stack:
        m = stack.pop()
        if m.__name__ in seen or not _followed(m):
            continue
        seen[m.__name__] = Path(m.__file__).resolve()
        for value in list(vars(m).values()):
            if isinstance(value, types.ModuleType) and hasattr(value, "__path__"):
                continue  # a package object (see the docstring)
            dep = _module_of(value)
            if dep is not None and dep.__name__ not in seen:
                stack.append(dep)
    return sorted(seen.values())


_IMPORT = re.compile(r"^(?:from\s+([\w.]+)\s+import|import\s+([\w.]+))", re.M)


def _imported_modules(source: str) -> list[types.ModuleType]:
    """The quadafc modules a generated source imports (imported now if needed)."""
    out = []
    for a, b in _IMPORT.findall(source):
        name = a or b
        if name.split(".")[0] == "quadafc":
            out.append(importlib.import_module(name))
    return out


def module_key(source: str, files: Iterable[Path]) -> str:
    """Hash of a generated module's text, the files it depends on and the toolchain."""
    import numba

    h = hashlib.sha256(source.encode())
    import llvmlite
    import numpy

    h.update(
        f"{sys.version}|{numba.__version__}|{llvmlite.__version__}|{numpy.__version__}".encode()
    )
    for p in sorted(set(files)):
        h.update(str(p).encode())
        try:
            h.update(p.read_bytes())
        except OSError:
            h.update(b"<unreadable>")
    return h.hexdigest()[:20]


def load_module(
    stem: str,
    source: str,
    roots: Iterable[types.ModuleType],
    packages: Iterable[str] = (),
    injected: dict[str, Any] | None = None,
) -> types.ModuleType:
    """Write (once) and import the generated module ``source``; ``roots`` are the modules
    its code comes from (for the cache key). ``injected`` globals (functions that cannot
    be imported by name) make it an in-memory module, compiled in each process."""
    # Memo of this process's generated modules; a root's file stamp is part of it so that
    # a module edited and reloaded in this process is hashed again.
    stamps = tuple(_stamp(m) for m in roots)
    memo = (stem, source, tuple(id(v) for v in (injected or {}).values()), stamps)
    if memo in _BY_SOURCE:  # this process generated it already: skip hashing the sources
        return _BY_SOURCE[memo]
    roots = list(roots) + _imported_modules(source)
    materialize(*roots)
    files = dependencies([m for m in roots if m.__name__ != "__main__"], packages)
    key = module_key(source, files)
    if injected:
        key += "_" + "_".join(f"{id(v):x}" for v in injected.values())
    name = f"quadafc_generated.{stem}_{key}"
    with _LOCK:
        if "quadafc_generated" not in sys.modules:  # a namespace for generated modules
            pkg = types.ModuleType("quadafc_generated")
            pkg.__path__ = []
            sys.modules["quadafc_generated"] = pkg
        if name in _LOADED:
            return _LOADED[name]
        folder = None if injected else _kernels_dir()
        if folder is None:  # nowhere to cache: an in-memory module, compiled per process
            mod = types.ModuleType(name)
            mod.__dict__["_CACHE"] = False
            mod.__dict__["_INJECTED"] = dict(injected or {})
            filename = f"<{name}>"
            # its source stays readable (inspect.getsource), as the lane rewrite needs
            linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
            mod.__file__ = None
            exec(compile(source, filename, "exec"), mod.__dict__)
        else:
            path = folder / f"{stem}_{key}.py"
            if not path.exists():
                fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
                with os.fdopen(fd, "w") as f:
                    f.write(source)
                os.replace(tmp, path)
            spec = importlib.util.spec_from_file_location(name, path)
            assert spec is not None and spec.loader is not None
            mod = importlib.util.module_from_spec(spec)
            sys.modules[name] = mod
            spec.loader.exec_module(mod)
        _LOADED[name] = mod
        _BY_SOURCE[memo] = mod
        return mod


def compile_for(module: types.ModuleType, function: str, args: tuple) -> None:
    """Compile ``module.function`` for ``args`` (the values it is about to be called with)
    unless this process has it: under a lock on the module's file, so that processes
    needing the same kernel at once (a Dask cluster's workers starting a sweep, test
    workers) compile it once between them, the others waiting, then loading the machine
    code from the disk cache as any later process does. Where there is no cache file (an
    in-memory module) or no ``fcntl`` (not POSIX), each process compiles its own."""
    disp = getattr(module, function)
    sig = tuple(disp.typeof_pyval(a) for a in args)
    if sig in disp.overloads:
        return
    f = getattr(module, "__file__", None)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        fcntl = None
    if not f or fcntl is None:
        disp.compile(sig)
        return
    with open(Path(f).with_suffix(".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)  # released when the file is closed
        disp.compile(sig)


def is_compiled(module: types.ModuleType, function: str) -> bool:
    """Whether ``module.function`` has machine code on disk already (Numba's index file)."""
    f = getattr(module, "__file__", None)
    if not f:
        return False
    p = Path(f)
    pattern = f"{p.stem}.{function}-*.nbi"
    places = [p.parent / "__pycache__"]
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    if numba_dir:
        places.append(Path(numba_dir) / p.parent.relative_to(p.parent.anchor))
    return any(any(d.glob(pattern)) for d in places if d.is_dir())


def options_source(options: dict[str, Any]) -> str:
    """Numba options as keyword-argument text, in a fixed order (a set's repr is not)."""
    parts = []
    for k in sorted(options):
        v = options[k]
        if isinstance(v, (set, frozenset)):
            v = sorted(v)
            parts.append(f"{k}=set({v!r})")
        else:
            parts.append(f"{k}={v!r}")
    return ", ".join(parts)


def entry_point(lk: LazyKernel) -> Any:
    """A disk-cached dispatcher that calls kernel ``lk`` from Python."""
    fn = lk.py_func
    params = ", ".join(inspect.signature(fn).parameters)
    mod = sys.modules[fn.__module__]
    source = (
        f'"""Generated entry for {fn.__module__}.{fn.__name__}; do not edit."""\n'
        "import numba\n"
        f"from {fn.__module__} import {fn.__name__} as _impl\n"
        "_CACHE = globals().get('_CACHE', True)\n\n\n"
        f"@numba.njit(cache=_CACHE, {options_source(lk.options)})\n"
        f"def entry({params}):\n"
        f"    return _impl({params})\n"
    )
    stem = f"entry_{fn.__module__.replace('.', '_')}_{fn.__name__}"
    return load_module(stem, source, [mod]).entry
