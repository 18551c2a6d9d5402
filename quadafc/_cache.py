"""Where Numba keeps quadafc's compiled kernels.

Numba keys its on-disk cache by each function's own source file, but a kernel also bakes in
constants and inlined code from other modules (``_layout.py``, the fuzzy engine...). After
an edit or a partial update those would be stale, silently. So the package's kernels are
cached in a folder named after a hash of all of quadafc's source: any change to any file
gives a fresh folder. The folder is ``$QUADAFC_CACHE_DIR`` or ``~/.cache/quadafc``, then
the hash; if it cannot be created, Numba's default (``__pycache__``) is used. Only the
dispatchers created while quadafc imports are affected: ``numba.config.CACHE_DIR`` is put
back afterwards.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_ROOT = Path(__file__).resolve().parent


def _folder() -> str | None:
    h = hashlib.sha256()
    for p in sorted(_ROOT.rglob("*.py")):
        h.update(p.relative_to(_ROOT).as_posix().encode())
        h.update(p.read_bytes())
    base = os.environ.get("QUADAFC_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "quadafc",
    )
    path = os.path.join(base, h.hexdigest()[:20])
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".writable")
        with open(probe, "w"):
            pass
    except OSError:
        return None
    return path


def enter() -> object:
    """Point Numba's cache at quadafc's folder; returns what to restore."""
    import numba

    previous = numba.config.CACHE_DIR
    folder = _folder()
    if folder is not None:
        numba.config.CACHE_DIR = folder
    return previous


def leave(previous: object) -> None:
    import numba

    numba.config.CACHE_DIR = previous


def folder() -> str | None:
    """The folder this version of quadafc caches its kernels in."""
    return _folder()
