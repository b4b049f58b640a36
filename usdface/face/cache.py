"""The user cache folder for derived face data (never the repository or a shared folder).

``$USDFACE_CACHE_DIR``, else ``$XDG_CACHE_HOME/usdface``, else
``~/.cache/usdface``. Entries are npz files named by a key derived from
their inputs (file names, sizes, modification times), written atomically,
so a stale or half-written entry is never read.
"""

from __future__ import annotations

import hashlib
import logging
import os
import zipfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..errors import OutputError
from ..fileio import atomic_path

log = logging.getLogger(__name__)


def cache_dir() -> Path:
    """The folder cache entries live in (not created here)."""
    explicit = os.environ.get("USDFACE_CACHE_DIR")
    if explicit:
        return Path(explicit).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "usdface"


def files_key(label: str, files: Iterable[str | os.PathLike[str]], version: str) -> str:
    """A key that changes when any file's name, size or modification time changes.

    >>> import tempfile, pathlib, os
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "a.obj"; _ = f.write_text("v 0 0 0")
    >>> before = files_key("x", [f], "1")
    >>> os.utime(f, ns=(1, 1)); before == files_key("x", [f], "1")
    False
    """
    digest = hashlib.sha1(f"{label}\0{version}".encode())
    for file in files:
        stat = Path(file).stat()
        digest.update(f"\0{Path(file).name}\0{stat.st_size}\0{stat.st_mtime_ns}".encode())
    return f"{label}-{digest.hexdigest()[:20]}"


def load_entry(key: str) -> dict[str, np.ndarray] | None:
    """The arrays stored under ``key``, or None when absent or unreadable."""
    path = cache_dir() / f"{key}.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        log.warning("ignoring unreadable cache entry %s: %s", path, exc)
        return None


def store_entry(key: str, arrays: dict[str, np.ndarray]) -> Path | None:
    """Store ``arrays`` under ``key`` atomically; returns the path, or None when the folder is not writable."""
    path = cache_dir() / f"{key}.npz"
    try:
        with atomic_path(path) as temporary:
            np.savez(temporary, **arrays)
    except (OSError, OutputError) as exc:  # a cache that cannot be written never fails the caller
        log.warning("cannot write cache entry %s: %s", path, exc)
        return None
    return path
