"""The user cache folder for derived data (never the repository or a shared folder).

``$USDFACE_CACHE_DIR``, else ``$XDG_CACHE_HOME/usdface``, else
``~/.cache/usdface``. Entries are npz files named by a key derived from
their inputs (file names, sizes, modification times), written atomically,
so a stale or half-written entry is never read. File entries (any format,
:func:`store_file`) carry a stamp of their size and modification time, so
one changed in place after it was stored is not used again.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import zipfile
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from .errors import OutputError
from .fileio import atomic_path, atomic_write_text, remove_stale_temporaries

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
            # The keys are array names, never savez's allow_pickle (numpy 1.26 has no such parameter to pass instead).
            np.savez(temporary, **arrays)  # type: ignore[arg-type]  # the stub matches **arrays against allow_pickle: bool
    except (OSError, OutputError) as exc:  # a cache that cannot be written never fails the caller
        log.warning("cannot write cache entry %s: %s", path, exc)
        return None
    return path


def _stamp_path(path: Path) -> Path:
    return path.with_name(f"{path.name}.stamp")


def _stamp(path: Path) -> dict[str, int]:
    status = path.stat()
    return {"size": status.st_size, "mtime_ns": status.st_mtime_ns}


def file_entry(key: str, suffix: str) -> Path | None:
    """The cache file stored under ``key`` by :func:`store_file`, or None when absent or changed since."""
    path = cache_dir() / f"{key}{suffix}"
    try:
        recorded = json.loads(_stamp_path(path).read_text(encoding="utf-8"))
        if recorded == _stamp(path):
            return path
    except (OSError, ValueError):
        return None
    log.info("ignoring cache entry %s: it changed after it was stored", path)
    return None


def store_file(key: str, suffix: str, write: Callable[[Path], object]) -> Path | None:
    """Store the file ``write(temporary path)`` makes under ``key`` atomically; None when the folder is not writable.

    Two processes storing the same key at once both leave a complete file;
    the stamp of the one renamed last may lose to the other's, which only
    makes the next reader store the entry again.
    """
    path = cache_dir() / f"{key}{suffix}"
    remove_stale_temporaries(path.parent)  # left by a writer that was killed
    try:
        with atomic_path(path) as temporary:
            write(temporary)
            stamp = _stamp(temporary)
        atomic_write_text(_stamp_path(path), json.dumps(stamp) + "\n")
    except (OSError, OutputError) as exc:  # a cache that cannot be written never fails the caller
        log.warning("cannot write cache entry %s: %s", path, exc)
        return None
    return path


def place_file(source: Path, target: str | os.PathLike[str]) -> Path:
    """Put a copy of ``source`` at ``target``, atomically (a rename over whatever was there).

    A copy rather than a link: a tool that saves the target in place (USD can
    append to a ``.usdc`` it saves) changes that file only. Copying the
    built-in face costs a few milliseconds.
    """
    target = Path(target)
    with atomic_path(target) as temporary:
        shutil.copyfile(source, temporary)
    return target
