"""Writing results: atomic files, so nothing a user asked to save is half-written."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "write_csv", "write_json"]


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` then rename the temporary file onto ``path``.

    The temporary file lives in the destination folder (same file system, so the rename is
    atomic); it is removed if ``write`` fails.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file ordinary permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | Path, data: Any) -> Path:
    """Atomically write ``data`` as indented JSON (NaN is refused: undefined values are null)."""

    def w(p: Path) -> None:
        p.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")

    return atomic_write(path, w)


def write_csv(path: str | Path, df: Any) -> Path:
    """Atomically write a DataFrame as CSV with pyarrow's writer: every float in its
    shortest exact (round-trip) form, about 7x faster than pandas' writer."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    table = pa.Table.from_pandas(df, preserve_index=False)
    return atomic_write(path, lambda p: pcsv.write_csv(table, p))
