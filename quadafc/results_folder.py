"""A command's results folder, replaced as a whole: a reader never sees two runs mixed.

``quadafc run`` and ``quadafc study`` write every file into a fresh temporary folder beside
the target, ``.NAME.tmp-HOST-PID-TOKEN`` (same file system, so renames are atomic), write
``manifest.json`` last (each file with its size and SHA-256, the command line, the quadafc
version), and only then put the new folder in place of the old one:

- on Linux, ``renameat2(RENAME_EXCHANGE)`` swaps the two folders in one step: a reader of
  ``DIR`` sees the old complete folder or the new complete folder, nothing in between;
- where the file system cannot exchange (some network and FUSE file systems), two renames:
  ``DIR`` -> ``.DIR.old-...``, then the new folder -> ``DIR``. Between them (microseconds)
  ``DIR`` does not exist; a reader sees no folder, never a mix, and a process killed exactly
  there leaves both folders beside it, which the next run resolves by putting the old one
  back.

The old folder is then deleted. A process killed at any point leaves ``DIR`` as it was (or
as it is to be) plus at most one leftover ``.DIR.tmp-...`` / ``.DIR.old-...`` folder, which
the next run into the same parent removes: only names of that pattern, made on this host
(``HOST``) by a process (``PID``) that is no longer alive.

Which existing folders may be replaced (:func:`check_replaceable`): a new or empty one, or
one whose ``manifest.json`` says the same command wrote it and which holds no other results
folder. Anything else -- a folder of other files, another command's results, a folder from
a quadafc before manifests -- is refused unless ``force``: nothing that is not ours is
deleted without being asked.
"""

from __future__ import annotations

import contextlib
import ctypes
import datetime
import errno
import hashlib
import json
import os
import re
import secrets
import shutil
import socket
import stat
from collections.abc import Iterator, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from quadafc.errors import ConfigError
from quadafc.io import checkpoint

__all__ = [
    "MANIFEST",
    "check_replaceable",
    "clean_leftovers",
    "read_manifest",
    "replacing",
    "verify",
    "write_manifest",
]

#: The completion marker, written last inside the temporary folder.
MANIFEST = "manifest.json"
_FORMAT = "quadafc-results"
_LEFTOVER = re.compile(
    r"\.(?P<name>.+)\.(?P<kind>tmp|old)-(?P<host>[A-Za-z0-9-]*)-(?P<pid>\d+)-[0-9a-f]{8}"
)


def _host() -> str:
    """This host's name as a file-name part: processes on two hosts sharing a folder (NFS,
    containers on one volume) can have the same pid; each cleans only its own leftovers."""
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:32]


def read_manifest(folder: str | Path) -> dict[str, Any] | None:
    """The manifest of a results folder quadafc wrote, or None (no manifest, not readable,
    or another kind of ``manifest.json``, such as a sweep folder's)."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != _FORMAT:
        return None
    return data


def _sha256(path: Path, sync: bool = False) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
        if sync:  # the data is on disk before the folder that holds it is renamed into place
            os.fsync(f.fileno())
    return h.hexdigest()


def _files(folder: Path) -> list[str]:
    """Every regular file under ``folder`` but the manifest, as sorted POSIX relative paths."""
    found = []
    for root, dirs, names in os.walk(folder):
        dirs.sort()
        for n in names:
            p = Path(root) / n
            if p.is_file() and not p.is_symlink():
                found.append(p.relative_to(folder).as_posix())
    return sorted(f for f in found if f != MANIFEST)


def verify(folder: str | Path) -> list[str]:
    """What is wrong with a results folder: [] when its manifest lists exactly the files it
    holds with their sizes and SHA-256; otherwise one line per problem."""
    folder = Path(folder)
    m = read_manifest(folder)
    if m is None:
        return [f"{folder}: no quadafc {MANIFEST} (an unfinished or foreign folder)"]
    listed = m.get("files", {})
    problems = []
    for rel in sorted(set(listed) | set(_files(folder))):
        p = folder / rel
        if rel not in listed:
            problems.append(f"{rel}: not in the manifest")
        elif not p.is_file():
            problems.append(f"{rel}: missing")
        elif p.stat().st_size != listed[rel]["bytes"] or _sha256(p) != listed[rel]["sha256"]:
            problems.append(f"{rel}: not the file the manifest lists")
    return problems


def _version() -> str:
    # as quadafc.__version__, which this layer cannot import (the package imports everything)
    try:
        return metadata.version("quadafc")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def write_manifest(folder: str | Path, command: str, argv: Sequence[str]) -> Path:
    """Write ``folder/manifest.json``: every file under ``folder`` with its size and SHA-256
    (each synced to disk first), ``quadafc command`` and its arguments ``argv``, the quadafc
    version and the time (UTC). Written last, it marks the folder complete."""
    folder = Path(folder)
    data = {
        "format": _FORMAT,
        "version": 1,
        "command": command,
        "argv": ["quadafc", *argv],
        "quadafc_version": _version(),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "files": {
            rel: {"bytes": (folder / rel).stat().st_size, "sha256": _sha256(folder / rel, True)}
            for rel in _files(folder)
        },
    }
    with (folder / MANIFEST).open("w", encoding="utf-8") as f:
        f.write(json.dumps(data, indent=2) + "\n")
        f.flush()
        os.fsync(f.fileno())
    return folder / MANIFEST


def check_replaceable(out: str | Path, command: str, *, force: bool = False,
                      flag: str = "--out") -> None:  # fmt: skip
    """Refuse (:class:`ConfigError` naming ``flag``) an existing ``out`` that ``quadafc
    command`` must not replace: one holding files quadafc did not write for this command
    (unless ``force``), or, even with ``force``, the current folder or one that holds it."""
    out = Path(out)
    if not out.is_dir():
        return  # new (or a file, which check_output_folder refuses)
    real, here = out.resolve(), Path.cwd().resolve()
    if real == here or real in here.parents:
        raise ConfigError(flag, str(out), "a folder other than the current one or one that "
                          "holds it (the results folder is replaced as a whole)")  # fmt: skip
    if force or not any(out.iterdir()):
        return
    m = read_manifest(out)
    again = f"a new folder, or one that 'quadafc {command}' wrote (it is replaced as a whole)"
    if m is None:
        raise ConfigError(flag, str(out), f"{again}; this folder has no quadafc {MANIFEST}, "
                          "so it is left alone: --force replaces it and all it holds")  # fmt: skip
    if m.get("command") != command:
        raise ConfigError(flag, str(out), f"{again}; this folder holds the results of "
                          f"'quadafc {m.get('command')}': --force replaces it")  # fmt: skip
    for root, dirs, names in os.walk(out):
        if Path(root) != out and MANIFEST in names:
            raise ConfigError(flag, str(out), f"{again}; {Path(root)} inside it holds other "
                              "results: --force replaces them too")  # fmt: skip
        dirs.sort()


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def clean_leftovers(parent: str | Path) -> list[Path]:
    """Remove the temporary folders runs killed while writing left in ``parent``: names
    ``.NAME.tmp-HOST-PID-TOKEN`` / ``.NAME.old-HOST-PID-TOKEN`` made on this host by a
    process no longer alive, owned by this user. An ``old`` folder whose ``NAME`` is missing
    (a kill between the two renames of the fallback swap) is put back instead. Returns the
    paths removed or restored; a leftover that cannot be removed is left, never an error."""
    parent, host, done = Path(parent), _host(), []
    try:
        entries = sorted(parent.iterdir())
    except OSError:
        return done
    for p in entries:
        m = _LEFTOVER.fullmatch(p.name)
        if not m or m["host"] != host or _alive(int(m["pid"])):
            continue
        try:
            st = p.lstat()
            if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.geteuid():
                continue
            target = parent / m["name"]
            if m["kind"] == "old" and not os.path.lexists(target):
                p.rename(target)  # the old complete folder, back where it was
            else:
                shutil.rmtree(p)
            done.append(p)
        except OSError:
            continue
    return done


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux ``renameat2``); False where unsupported."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2  # glibc >= 2.28
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]  # fmt: skip
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    e = ctypes.get_errno()
    if e in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(e, os.strerror(e), str(b))


def _swap(new: Path, target: Path, tag: str) -> Path | None:
    """Put ``new`` at ``target``; return where the old folder now is (None if there was
    none)."""
    if not os.path.lexists(target):
        os.rename(new, target)
        return None
    if _exchange(new, target):
        return new  # the temporary name now holds the old folder
    old = target.parent / f".{target.name}.old-{tag}"
    os.rename(target, old)
    checkpoint("between renames")
    try:
        os.rename(new, target)
    except BaseException:
        os.rename(old, target)
        raise
    return old


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def replacing(out: str | Path, command: str, argv: Sequence[str], *, force: bool = False,
              flag: str = "--out") -> Iterator[Path]:  # fmt: skip
    """Yield a fresh temporary folder to write ``quadafc command``'s results into; when the
    block ends without an exception, write the manifest and put the folder in place of
    ``out`` as a whole (see the module docstring). On an exception the temporary folder is
    removed and ``out`` is left as it was. ``argv`` is the command line, for the manifest.
    """
    target = Path(out).resolve()  # a symbolic link to a folder: replace the folder it names
    check_replaceable(out, command, force=force, flag=flag)
    target.parent.mkdir(parents=True, exist_ok=True)
    clean_leftovers(target.parent)
    tag = f"{_host()}-{os.getpid()}-{secrets.token_hex(4)}"
    tmp = target.parent / f".{target.name}.tmp-{tag}"
    tmp.mkdir()
    try:
        checkpoint("begin")
        yield tmp
        checkpoint("manifest")
        write_manifest(tmp, command, argv)
        _fsync_dir(tmp)
        # Again: another process may have put something at ``out`` while this one wrote.
        check_replaceable(out, command, force=force, flag=flag)
        checkpoint("swap")
        old = _swap(tmp, target, tag)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_dir(target.parent)
    checkpoint("swapped")
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
