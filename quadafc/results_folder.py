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
one whose ``manifest.json`` says the same command wrote it and which holds nothing its
manifest does not list. Anything else -- a folder of other files, another command's
results, one of those nested at any depth, a folder from a quadafc before manifests -- is
refused unless ``force``: nothing that is not ours is deleted without being asked. And no
command writes inside another command's results folder (:func:`check_outside_results`):
what it wrote there would go when that folder is replaced.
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
import stat
from collections.abc import Iterator, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from quadafc.errors import ConfigError
from quadafc.io import checkpoint, host_name, partial_path

try:
    import fcntl
except ImportError:  # not POSIX: no lock (the checks before each swap remain)
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "MANIFEST",
    "check_outside_results",
    "check_replaceable",
    "clean_leftovers",
    "holder",
    "locked",
    "owner",
    "partial_path",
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
#: A file being written (``animate``'s movie): ``.NAME.part-HOST-PID-TOKEN.SUFFIX``.
_PARTIAL = re.compile(
    r"\.(?P<name>.+)\.part-(?P<host>[A-Za-z0-9-]*)-(?P<pid>\d+)-[0-9a-f]{8}(\.[A-Za-z0-9]+)?"
)
#: The lock file beside a folder a long command (``tune``) holds: ``.NAME.quadafc-lock``.
_LOCK = ".quadafc-lock"


_host = host_name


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


def owner(folder: str | Path, legacy: bool = True) -> str | None:
    """The quadafc command whose results ``folder`` holds, or None: a results folder's
    manifest names it; a sweep folder has a ``manifest.json`` of its own kind (``"sweep"``);
    with ``legacy``, a tuning folder from before tunings wrote a manifest holds
    ``population.npz`` (``"tune"``). A ``manifest.json`` of another program's (a web app's)
    is not ours: None.
    """
    folder = Path(folder)
    m = read_manifest(folder)
    if m is not None:
        return str(m.get("command"))
    try:
        raw = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raw = None
    if isinstance(raw, dict) and isinstance(raw.get("format"), int) and "spec_sha256" in raw:
        return "sweep"
    with contextlib.suppress(OSError):
        if legacy and (folder / "population.npz").is_file():
            return "tune"
    return None


def holder(path: str | Path) -> tuple[Path, str] | None:
    """The nearest folder above ``path`` (not ``path`` itself) that holds a quadafc
    command's results, with that command (:func:`owner`); None when there is none. Results
    written inside another command's folder would be deleted when that command replaces its
    folder as a whole, and would make its manifest wrong: they are refused."""
    try:
        real = Path(path).resolve()
    except (OSError, RuntimeError):
        return None
    for up in real.parents:
        cmd = owner(up, legacy=False)  # only a manifest: a population.npz may be anyone's
        if cmd is not None:
            return up, cmd
    return None


def check_outside_results(out: str | Path, flag: str = "--out") -> None:
    """Refuse (:class:`ConfigError` naming ``flag``) an ``out`` inside a folder that holds a
    quadafc command's results (:func:`holder`)."""
    h = holder(out)
    if h is not None:
        up, cmd = h
        raise ConfigError(flag, str(out), f"a path outside other results ({up} holds the "
                          f"results of 'quadafc {cmd}'; what is written inside them breaks "
                          "their manifest and goes when they are replaced): a folder beside "
                          f"it, e.g. {up.name}-{Path(out).name}")  # fmt: skip


def _foreign(out: Path, listed: dict) -> Path | None:
    """The first entry under ``out`` that its manifest does not list (a file, a symbolic
    link, a special file; the manifest itself aside), or None."""
    for root, dirs, names in os.walk(out):
        dirs.sort()
        here = Path(root)
        for n in sorted(names) + [d for d in dirs if (here / d).is_symlink()]:
            rel = (here / n).relative_to(out).as_posix()
            if rel == MANIFEST:
                continue
            if rel not in listed or not stat.S_ISREG((here / n).lstat().st_mode):
                return here / n
    return None


def check_replaceable(out: str | Path, command: str, *, force: bool = False,
                      flag: str = "--out") -> None:  # fmt: skip
    """Refuse (:class:`ConfigError` naming ``flag``) an ``out`` that ``quadafc command``
    must not write: inside another command's results folder (:func:`holder`, even with
    ``force``); the current folder or one that holds it (even with ``force``); or, unless
    ``force``, an existing non-empty folder that is not this command's results or that
    holds anything its manifest does not list: a file of the user's, another results folder
    nested at any depth. Nothing quadafc did not write for this command is deleted without
    being asked."""
    out = Path(out)
    check_outside_results(out, flag)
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
        cmd = owner(out)
        if cmd is not None:
            raise ConfigError(flag, str(out), f"{again}; this folder holds the results of "
                              f"'quadafc {cmd}': --force replaces it")  # fmt: skip
        raise ConfigError(flag, str(out), f"{again}; this folder has no quadafc {MANIFEST}, "
                          "so it is left alone: --force replaces it and all it holds")  # fmt: skip
    if m.get("command") != command:
        raise ConfigError(flag, str(out), f"{again}; this folder holds the results of "
                          f"'quadafc {m.get('command')}': --force replaces it")  # fmt: skip
    listed = m.get("files")
    extra = _foreign(out, listed if isinstance(listed, dict) else {})
    if extra is None:
        return
    for up in [extra, *extra.parents]:
        if up == out:
            break
        cmd = owner(up) if up.is_dir() else None
        if cmd is not None:
            raise ConfigError(flag, str(out), f"{again}; {up} inside it holds the results of "
                              f"'quadafc {cmd}': --force replaces them too")  # fmt: skip
    raise ConfigError(flag, str(out), f"{again}; {extra} inside it is not a file 'quadafc "
                      f"{command}' wrote there: --force replaces it too")  # fmt: skip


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
    """Remove what commands killed while writing left in ``parent``: folders
    ``.NAME.tmp-HOST-PID-TOKEN`` / ``.NAME.old-HOST-PID-TOKEN`` and files
    ``.NAME.part-HOST-PID-TOKEN.SUFFIX`` made on this host by a process no longer alive,
    owned by this user, and lock files no process holds. An ``old`` folder whose ``NAME`` is missing
    (a kill between the two renames of the fallback swap) is put back instead. Returns the
    paths removed or restored; a leftover that cannot be removed is left, never an error."""
    parent, host, done = Path(parent), _host(), []
    try:
        entries = sorted(parent.iterdir())
    except OSError:
        return done
    for p in entries:
        if p.name.startswith(".") and p.name.endswith(_LOCK) and _drop_stale_lock(p):
            done.append(p)
            continue
        part = _PARTIAL.fullmatch(p.name)
        if part and part["host"] == host and not _alive(int(part["pid"])):
            with contextlib.suppress(OSError):
                st = p.lstat()
                if stat.S_ISREG(st.st_mode) and st.st_uid == os.geteuid():
                    p.unlink()
                    done.append(p)
            continue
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


def _take(lock: Path) -> int | None:
    """An open descriptor holding ``lock``'s flock, the file still at that path; None when
    another process holds it. A lock file removed (by its holder's release) between the
    open and the flock is opened again, so two processes never hold two inodes of it."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        try:
            if os.stat(lock, follow_symlinks=False).st_ino == os.fstat(fd).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _drop_stale_lock(lock: Path) -> bool:
    """Remove a lock file no process holds (its holder was killed); False if it is held or
    not a regular file of this user's."""
    if fcntl is None:
        return False
    try:
        st = lock.lstat()
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.geteuid():
            return False
        fd = _take(lock)
    except OSError:
        return False
    if fd is None:
        return False
    try:
        lock.unlink()
    except OSError:
        return False
    finally:
        os.close(fd)
    return True


@contextlib.contextmanager
def locked(out: str | Path, flag: str = "--out") -> Iterator[None]:
    """Hold ``out`` exclusively for the block: a ``flock`` on ``.NAME.quadafc-lock`` beside
    it (the folder itself is replaced, so it cannot hold the lock), released when the block
    ends or the process dies (even by SIGKILL; the next command into the parent removes the
    file). A second holder gets a :class:`ConfigError` naming ``flag`` at once."""
    target = Path(out).resolve()
    if fcntl is None:
        yield
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    lock = target.parent / f".{target.name}{_LOCK}"
    try:
        fd = _take(lock)
    except OSError as e:
        why = f"a folder whose parent is writable ({e.strerror})"
        raise ConfigError(flag, str(out), why) from None
    if fd is None:
        raise ConfigError(flag, str(out), "a folder no other quadafc command is writing "
                          f"(another one holds {lock.name})")  # fmt: skip
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()  # while held: a waiter that opened it finds another inode, retries
        os.close(fd)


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
