"""Reading inputs and writing results.

Inputs: :func:`read_text` and :func:`read_toml` turn every way a file can be unreadable
(missing, a folder, not UTF-8, too large, nested too deeply, not TOML) into one
:class:`~quadafc.errors.ConfigError` that names the key and the path -- never what the file
holds, so pointing a key at a private file does not print it. A UTF-8 byte-order mark
(written by some Windows editors) is accepted and ignored.

Outputs: atomic files, so nothing a user asked to save is half-written.
"""

from __future__ import annotations

import json
import math
import os
import re
import secrets
import socket
import stat
import threading
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from quadafc.errors import ConfigError, renamed_keys, same_key

__all__ = [
    "CSV_DIGITS",
    "TIMESERIES_FORMATS",
    "atomic_write",
    "checkpoint",
    "from_table",
    "host_name",
    "json_safe",
    "partial_path",
    "read_text",
    "read_toml",
    "round_significant",
    "set_path",
    "write_csv",
    "write_json",
    "write_parquet",
]

#: Largest input file read, bytes. Scenario, sweep and .fis files are a few kB; this bounds
#: what a mistaken path (a log, a disk image) can cost before it is refused.
MAX_INPUT_BYTES = 1 << 20
_BOM = "\ufeff"


def _special_kind(mode: int) -> str:
    for test, kind in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):  # fmt: skip
        if test(mode):
            return kind
    return "not a regular file"


def read_text(path: str | Path, field: str, what: str, max_bytes: int = MAX_INPUT_BYTES) -> str:
    """The text of a UTF-8 file (a leading byte-order mark dropped).

    Raises :class:`ConfigError` naming ``field`` and the path (``what`` names the
    expected kind of file, e.g. ``"TOML scenario file"``) if the file is missing, unreadable,
    larger than ``max_bytes`` or not UTF-8. The message never quotes the file's content.
    """
    p = Path(path)
    try:
        # A special file is refused before it is opened (opening some devices acts), and
        # O_NONBLOCK keeps one swapped in since from blocking the open (a FIFO with no
        # writer waits forever; for a regular file the flag does nothing).
        mode = os.stat(p).st_mode
        if not stat.S_ISREG(mode) and not stat.S_ISDIR(mode):
            kind = _special_kind(mode)
            raise ConfigError(field, str(p), f"a {what}: a regular file (this is {kind})")
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
        with os.fdopen(fd, "rb") as f:
            st = os.fstat(f.fileno())
            if not stat.S_ISREG(st.st_mode):
                kind = _special_kind(st.st_mode)
                raise ConfigError(field, str(p), f"a {what}: a regular file (this is {kind})")
            if st.st_size > max_bytes:
                raise ConfigError(field, str(p), f"a {what} of at most {max_bytes} bytes "
                                  f"(this one has {st.st_size})")  # fmt: skip
            raw = f.read(max_bytes + 1)
    except OSError as e:
        raise ConfigError(field, str(p), f"a readable {what} ({e.strerror})") from None
    if len(raw) > max_bytes:  # a file that grew: st_size was not the whole story
        raise ConfigError(field, str(p), f"a {what} of at most {max_bytes} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(field, str(p), f"a {what} in UTF-8 (byte {e.start} is not UTF-8; "
                          "save the file as UTF-8)") from None  # fmt: skip
    return text[1:] if text.startswith(_BOM) else text


def read_toml(path: str | Path, field: str, what: str = "TOML file") -> dict[str, Any]:
    """Parse a TOML file read with :func:`read_text`; every failure is a :class:`ConfigError`
    naming ``field`` and the path, with the parser's position (never the text there)."""
    p = Path(path)
    text = read_text(p, field, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        # tomllib's message is "<reason> (at line L, column C)" and does not quote the text.
        raise ConfigError(field, str(p), f"valid TOML ({e})") from None
    except RecursionError:
        raise ConfigError(field, str(p), f"a {what} with arrays and tables nested less "
                          "deeply (the parser ran out of stack)") from None  # fmt: skip


def json_safe(data: Any) -> Any:
    """A copy of ``data`` that :func:`write_json` accepts: NaN and +-inf become None (JSON
    null), NumPy scalars and arrays become Python numbers and lists, tuples lists."""
    if isinstance(data, dict):
        return {str(k): json_safe(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [json_safe(v) for v in data]
    if hasattr(data, "tolist") and not isinstance(data, (str, bytes)):  # NumPy scalar/array
        return json_safe(data.tolist())
    if isinstance(data, float) and not math.isfinite(data):
        return None
    return data


def checkpoint(point: str) -> None:
    """A place a test can stop a writer: with ``QUADAFC_TEST_HOOK_FD`` set to an open file
    descriptor (a socket the test holds), write ``point`` and a newline to it and wait for
    one byte back, so the test can SIGKILL the process at exactly that point
    (tests/test_atomic_output.py). Unset, as in every ordinary run, it does nothing."""
    fd = os.environ.get("QUADAFC_TEST_HOOK_FD")
    if fd:
        os.write(int(fd), f"{point}\n".encode())
        os.read(int(fd), 1)


_UMASK_LOCK = threading.Lock()


def host_name() -> str:
    """This host's name as a file-name part: processes on two hosts sharing a folder (NFS,
    containers on one volume) can have the same pid; each cleans only its own leftovers."""
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:32]


def partial_path(target: str | Path) -> Path:
    """Where to write a file that is then renamed onto ``target``:
    ``.NAME.part-HOST-PID-TOKEN.SUFFIX`` beside it (the suffix kept, for writers that choose
    the format by it; host and pid, so that only a dead process's is ever removed)."""
    target = Path(target)
    tag = f"{host_name()}-{os.getpid()}-{secrets.token_hex(4)}"
    return target.parent / f".{target.name}.part-{tag}{target.suffix}"


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` then rename the temporary file onto ``path``.

    The temporary file lives in the destination folder (same file system, so the rename is
    atomic), named by :func:`partial_path`; it is removed if ``write`` fails, and one left by
    a killed process is removed by the next command writing there
    (:func:`quadafc.results_folder.clean_leftovers`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = partial_path(path)
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
            break
        except FileExistsError:  # 32 random bits taken: draw again
            continue
    with _UMASK_LOCK:  # reading the umask sets it: not twice at once from two threads
        umask = os.umask(0)
        os.umask(umask)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file ordinary permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    checkpoint(f"wrote {path.name}")
    return path


def write_json(path: str | Path, data: Any) -> Path:
    """Atomically write ``data`` as indented JSON (NaN is refused: undefined values are null)."""

    def w(p: Path) -> None:
        p.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")

    return atomic_write(path, w)


#: Significant digits ``write_csv(..., digits=N)`` accepts: 17 keeps every float64 exactly.
CSV_DIGITS = range(1, 18)

#: The file formats of a time series (``quadafc run --format``).
TIMESERIES_FORMATS = ("csv", "parquet")


def round_significant(values: Any, digits: int) -> Any:
    """``values`` (float64) each rounded to ``digits`` significant digits, correctly: the
    float nearest to the decimal ``f"{v:.{digits}g}"``, so its shortest form has at most
    ``digits`` significant digits. inf and NaN stay as they are."""
    import numpy as np

    if digits not in CSV_DIGITS:
        raise ConfigError("digits", digits, f"an integer from {CSV_DIGITS[0]} to {CSV_DIGITS[-1]}")
    a = np.asarray(values, dtype=np.float64)
    fmt = f"{{:.{digits}g}}".format
    return np.array([float(fmt(v)) for v in a.ravel().tolist()]).reshape(a.shape)


def _arrow_table(df: Any, digits: int | None = None) -> Any:
    """A pyarrow table of a DataFrame or of a dict of equal-length NumPy columns."""
    import pyarrow as pa

    if isinstance(df, dict):
        import numpy as np

        arrays = []
        for v in df.values():
            a = np.asarray(v)
            if a.dtype.kind == "f" and digits is not None:
                a = round_significant(a, digits)
            if a.dtype in (np.float64, np.int64):  # wrapped as it is: pa.array() would
                a = np.ascontiguousarray(a)  # import pandas (~0.2 s of a short run)
                typ = pa.float64() if a.dtype == np.float64 else pa.int64()
                arrays.append(pa.Array.from_buffers(typ, len(a), [None, pa.py_buffer(a)]))
            else:
                arrays.append(pa.array(a))
        return pa.Table.from_arrays(arrays, names=list(df))
    if digits is not None:  # only the float columns; integers and names stay exact
        floats = [c for c in df.columns if df[c].dtype.kind == "f"]
        if floats:
            df = df.copy()
            for c in floats:
                df[c] = round_significant(df[c].to_numpy(), digits)
    return pa.Table.from_pandas(df, preserve_index=False)


def write_csv(path: str | Path, df: Any, digits: int | None = None) -> Path:
    """Atomically write a DataFrame (or a dict of NumPy columns) as CSV with pyarrow's
    writer (about 7x faster than pandas').

    The float format: by default every float in its shortest exact form, the shortest
    decimal that reads back as the same float64 (Python's ``repr``: ``0.1``, ``1e-05``,
    ``-0``), so the file holds the computed bits. With ``digits`` (1 to 17) every float
    column is first rounded to that many significant digits (:func:`round_significant`) and
    then written in that shortest form: at most ``digits`` significant digits, a smaller
    file, values as ``float(f"{v:.{digits}g}")``. Integer and text columns are unchanged.
    """
    import pyarrow.csv as pcsv

    table = _arrow_table(df, digits)
    return atomic_write(path, lambda p: pcsv.write_csv(table, p))


def write_parquet(path: str | Path, df: Any) -> Path:
    """Atomically write a DataFrame (or a dict of NumPy columns) as a Parquet file
    (pyarrow, Snappy-compressed, every float64 exact); ``pandas.read_parquet`` or
    ``pyarrow.parquet.read_table`` read it."""
    import pyarrow.parquet as pq

    table = _arrow_table(df)
    return atomic_write(path, lambda p: pq.write_table(table, p))


def from_table(cls: type, data: Any, prefix: str, **extra: Any) -> Any:
    """Build a config dataclass from a TOML table, refusing unknown keys (fields whose names
    start with ``_`` are not keys); ``extra`` are further keyword arguments of ``cls``."""
    import dataclasses

    if not isinstance(data, dict):
        raise ConfigError(prefix, data, "a table")
    data = renamed_keys(cls, data, prefix)
    names = [f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")]
    for k in data:
        if k not in names:
            raise ConfigError(f"{prefix}.{k}", data[k], "one of " + ", ".join(names))
    data = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
    return cls(**data, **extra)


def set_path(d: dict, path: str, value: Any, prefix: str = "parameters") -> None:
    """Set ``value`` at a dotted path such as ``disturbance[0].amplitude`` in the nested
    table ``d`` (tables made on the way); a path through a missing list item or a non-table
    is a :class:`ConfigError` naming ``prefix.path``. A path naming a renamed key
    (``disturbance[0].delay``) sets the key the table already has under either name."""
    parts = path.split(".")
    node: Any = d
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        name, _, idx = part.partition("[")
        if idx:
            k = int(idx.rstrip("]"))
            lst = node.get(name)
            if not isinstance(lst, list) or k >= len(lst):
                why = f"a path into the base scenario ({name}[{k}] does not exist)"
                raise ConfigError(f"{prefix}.{path}", value, why)
            if last:
                lst[k] = value
            else:
                node = lst[k]
            continue
        if last:
            node[same_key(node, name)] = value
        else:
            nxt = node.setdefault(name, {})
            if not isinstance(nxt, dict):
                why = f"a path into tables ({name} is not one)"
                raise ConfigError(f"{prefix}.{path}", value, why)
            node = nxt
