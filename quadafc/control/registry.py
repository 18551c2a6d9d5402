"""The open scheme registry: names -> controller factories.

A scheme is named in a scenario (``scheme = "pid-ilafc"``), on the command line and in
sweeps. A name resolves, in order, to

1. a scheme registered in this process with :func:`register_scheme` (the paper's six are
   registered this way when quadafc is imported: there is no privileged path);
2. an entry point of an installed package in the group ``quadafc.schemes``
   (``[project.entry-points."quadafc.schemes"] my-pd = "mypkg.ctl:MyPD"``);
3. an import path ``"package.module:Attribute"``.

The factory is called with the scenario's ``[controller]`` options as keyword arguments
and returns a controller: a compiled one (:mod:`quadafc.control.protocol`) or a Python one
(:class:`quadafc.control.Controller`, which runs in the Python engine).

An import path is code: importing the module runs it, and the factory is called with the
file's options (``"os:system"`` with ``[controller] command = "..."`` runs a shell
command). The trust boundary (README, "Security"): an import path named in a *file*
(scenario, sweep or tuning spec; :func:`check_file_scheme`) is imported only when it is an
installed entry point's, when its module lies under the file's own folder (not an
installed package or the standard library), or when the user allows it
(:func:`allow_import`, ``--allow-import``, ``QUADAFC_ALLOW_IMPORT``). Names given in
Python or on the command line (``--scheme``) are the user's own choice and need nothing.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import re
import sys
import sysconfig
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from quadafc.control.schemes import BUILTIN, CascadeScheme
from quadafc.errors import ConfigError

__all__ = [
    "ALLOW_IMPORT_ENV",
    "SCHEMES",
    "SchemeEntry",
    "allow_import",
    "check_file_library",
    "check_file_scheme",
    "describe_schemes",
    "get_scheme",
    "make_controller",
    "register_scheme",
    "scheme_names",
]

GROUP = "quadafc.schemes"
_PATH = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")


@dataclass(frozen=True)
class SchemeEntry:
    """A registered scheme: its name, factory and one-line description."""

    name: str
    factory: Callable[..., Any]
    description: str = ""
    source: str = "registered"  # "built-in", "registered", "entry point" or "import path"


_REGISTRY: dict[str, SchemeEntry] = {}


def register_scheme(
    name: str,
    factory: Callable[..., Any],
    description: str = "",
    *,
    overwrite: bool = False,
    _source: str = "registered",
) -> None:
    """Make ``name`` a scheme: ``factory(**options)`` returns its controller.

    ``options`` are the scenario's ``[controller]`` table (empty by default). A class is a
    factory. Refuses to replace an existing name unless ``overwrite``.
    """
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][\w.+-]*", name):
        raise ConfigError("scheme name", name, "letters, digits and . _ + - (no spaces)")
    if not callable(factory):
        raise ConfigError(f"scheme {name!r} factory", factory, "a callable")
    if name in _REGISTRY and not overwrite:
        raise ConfigError("scheme name", name, "a name not yet registered (or overwrite=True)")
    if not description:
        doc = (getattr(factory, "__doc__", None) or "").strip().splitlines()
        description = doc[0] if doc else ""
    _REGISTRY[name] = SchemeEntry(name, factory, description, _source)


def unregister_scheme(name: str) -> None:
    """Remove a registered scheme (built-ins included)."""
    _REGISTRY.pop(name, None)


def _load_path(path: str, field: str) -> Any:
    mod_name, _, attr = path.partition(":")
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as e:
        raise ConfigError(field, path, f"an importable module:attribute ({e})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(field, path, f"an attribute {attr!r} of module {mod_name!r}")
        obj = getattr(obj, part)
    return obj


def _entry_point(name: str) -> SchemeEntry | None:
    for ep in entry_points(group=GROUP):
        if ep.name == name:
            try:
                factory = ep.load()
            except Exception as e:  # a broken plug-in must not break the others
                raise ConfigError("scheme", name, f"a loadable entry point ({e})") from None
            doc = (getattr(factory, "__doc__", None) or "").strip().splitlines()
            return SchemeEntry(name, factory, doc[0] if doc else "", "entry point")
    return None


#: Modules whose import paths files may name: comma-separated names (a name allows its
#: submodules too), ``*`` for any.
ALLOW_IMPORT_ENV = "QUADAFC_ALLOW_IMPORT"
_ALLOWED: ContextVar[tuple[str, ...]] = ContextVar("quadafc_allowed_imports", default=())


@contextlib.contextmanager
def allow_import(*modules: str) -> Iterator[None]:
    """Within the block, files may name import-path schemes of ``modules`` (``"mypkg"``
    allows ``mypkg.ctl:MyPD``; ``"*"`` any): what ``--allow-import`` does for a command."""
    token = _ALLOWED.set(_ALLOWED.get() + tuple(m.strip() for m in modules if m.strip()))
    try:
        yield
    finally:
        _ALLOWED.reset(token)


def _allowed(module: str) -> bool:
    names = [*_ALLOWED.get(), *os.environ.get(ALLOW_IMPORT_ENV, "").split(",")]
    return any(n.strip() == "*" or module == n.strip() or module.startswith(n.strip() + ".")
               for n in names if n.strip())  # fmt: skip


def _installed_roots() -> list[Path]:
    """Where installed packages, the standard library and quadafc itself live: never "the
    file's folder", even when a virtual environment or a checkout sits inside it."""
    roots = {sys.prefix, sys.base_prefix, sys.exec_prefix, str(Path(__file__).parents[1])}
    for key in ("stdlib", "platstdlib", "purelib", "platlib"):
        with contextlib.suppress(KeyError):
            roots.add(sysconfig.get_paths()[key])
    return [Path(r).resolve() for r in roots if r]


def _module_folders(top: str) -> list[Path] | None:
    """Where the top-level module ``top`` would be imported from, found without running
    any of its code (``find_spec`` of a top-level name imports nothing): None when it is
    not importable, [] for a module with no file (built into Python, frozen)."""
    mod = sys.modules.get(top)
    try:
        spec = mod.__spec__ if mod is not None else importlib.util.find_spec(top)
    except (ImportError, ValueError, AttributeError):
        return None
    if spec is None:
        return None
    places = list(spec.submodule_search_locations or [])
    if spec.origin and spec.has_location:
        places.append(spec.origin)
    return [Path(p).resolve() for p in places]


def check_file_scheme(name: Any, field: str, folder: str | Path) -> None:
    """Refuse, before anything is imported, an import-path scheme ``name`` read from a file
    in ``folder`` that is not trusted (module docstring): a :class:`ConfigError` naming
    ``field``, the path and how to allow it. Registered names, entry points and an import
    path equal to an installed entry point's pass; so do names that are no import path
    (:func:`get_scheme` judges those)."""
    if not isinstance(name, str) or name in _REGISTRY or not _PATH.match(name):
        return
    eps = entry_points(group=GROUP)
    if any(name in (ep.name, ep.value) for ep in eps):
        return  # the same code an installed entry point names
    module = name.partition(":")[0]
    if _allowed(module):
        return
    here = Path(folder).resolve()
    installed = _installed_roots()
    places = _module_folders(module.split(".")[0])
    if places is None:
        return  # not importable: nothing can run, and get_scheme says so
    if places and all(p.is_relative_to(here) and not any(p.is_relative_to(r) for r in installed)
                      for p in places):  # fmt: skip
        return
    raise ConfigError(field, name, f"a built-in or entry-point scheme, a module under the "
                      f"file's folder {here}, or an import allowed with --allow-import {module} "
                      f"(or {ALLOW_IMPORT_ENV}={module}): an import path in a file runs that "
                      "module's code (README, Security)")  # fmt: skip


def check_file_library(library: Path, field: str, folder: str | Path) -> None:
    """Refuse an exported C library (``scheme = "c"``) named in a file in ``folder`` that
    lies outside that folder, unless allowed (``--allow-import c``): loading a shared
    library runs its code, as importing a module does."""
    here = Path(folder).resolve()
    if Path(library).resolve().is_relative_to(here) or _allowed("c"):
        return
    raise ConfigError(field, str(library), f"a library folder under the file's folder {here}, "
                      f"or one allowed with --allow-import c (or {ALLOW_IMPORT_ENV}=c): "
                      "loading a C library runs its code (README, Security)")  # fmt: skip


def get_scheme(name: str, field: str = "scheme") -> SchemeEntry:
    """The scheme ``name`` (registered, entry point or import path) or a ConfigError."""
    if not isinstance(name, str):
        raise ConfigError(field, name, "a scheme name (quadafc schemes lists them)")
    if name in _REGISTRY:
        return _REGISTRY[name]
    ep = _entry_point(name)
    if ep is not None:
        return ep
    if _PATH.match(name):
        factory = _load_path(name, field)
        if not callable(factory):
            raise ConfigError(field, name, "a class or factory returning a controller")
        return SchemeEntry(name, factory, "", "import path")
    raise ConfigError(field, name, "one of " + ", ".join(scheme_names()) + ", or module:Class")


def make_controller(name: str, options: dict[str, Any] | None = None) -> Any:
    """The controller of scheme ``name`` built with ``options``."""
    entry = get_scheme(name)
    try:
        return entry.factory(**(options or {}))
    except TypeError as e:
        m = re.search(r"unexpected keyword argument '(\w+)'", str(e))
        if m:  # name the key, as every other refusal does
            key = m.group(1)
            raise ConfigError(f"controller.{key}", (options or {})[key],
                              f"an option scheme {name!r} takes ({e})") from None  # fmt: skip
        raise ConfigError(
            "controller", options or {}, f"options scheme {name!r} takes ({e})"
        ) from None


def scheme_names() -> list[str]:
    """Registered names and installed entry points."""
    names = list(_REGISTRY)
    names += [ep.name for ep in entry_points(group=GROUP) if ep.name not in _REGISTRY]
    return names


def describe_schemes() -> str:
    """One line per scheme: name, description and where it comes from."""
    rows = [(n, e.description, e.source) for n, e in _REGISTRY.items()]
    for ep in entry_points(group=GROUP):
        if ep.name not in _REGISTRY:
            rows.append((ep.name, ep.value, "entry point"))
    width = max(len(r[0]) for r in rows)
    lines = [f"{n:<{width}}  {d}" + ("" if s == "built-in" else f"  [{s}]") for n, d, s in rows]
    return "\n".join(lines)


#: The paper's six schemes, name -> their composition (a CascadeScheme: ``.afc``,
#: ``.inertia``, ``.self_tuning``, ``.description``). The registry holds these and any other.
SCHEMES: dict[str, CascadeScheme] = {
    name: CascadeScheme(name=name, description=description, **composition)
    for name, (description, composition) in BUILTIN.items()
}


def _builtin(scheme: CascadeScheme) -> Callable[[], CascadeScheme]:
    def factory() -> CascadeScheme:
        return scheme  # immutable; sharing it shares its generated module

    factory.__doc__ = scheme.description
    return factory


for _name, _scheme in SCHEMES.items():
    register_scheme(_name, _builtin(_scheme), _scheme.description, _source="built-in")


def _c_library(library: str, compiler: str | None = None) -> Any:
    """A controller exported as C (quadafc export-c), run in the loop: [controller] library"""
    from quadafc.control.c_library import CLibraryController

    return CLibraryController(library, compiler)


register_scheme("c", _c_library, _source="built-in")
