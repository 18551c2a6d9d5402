"""The kernel cache folder follows the package source, so no edit reuses stale code."""

from __future__ import annotations

import shutil

from quadafc import _cache


def test_cache_folder_changes_with_any_source_file(tmp_path, monkeypatch):
    src = tmp_path / "pkg"
    shutil.copytree(_cache._ROOT, src, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(_cache, "_ROOT", src)
    monkeypatch.setenv("QUADAFC_CACHE_DIR", str(tmp_path / "cache"))
    first = _cache.folder()
    assert first is not None and first.startswith(str(tmp_path / "cache"))
    assert _cache.folder() == first
    layout = src / "_layout.py"
    layout.write_text(layout.read_text() + "\n# edited\n")
    assert _cache.folder() != first


def test_unwritable_cache_falls_back_to_numba_default(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("QUADAFC_CACHE_DIR", str(blocker / "sub"))
    assert _cache.folder() is None
