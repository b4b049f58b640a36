"""Atomic file writes: every writer in usdface goes through here.

A file is written to a temporary sibling in the same directory and renamed
over the target only once complete, so a crash or a full disk never leaves a
half-written file where a good one was. Temporary names carry the writer's
process id (``.<stem>.<pid>.<random>.tmp<suffix>``), so
:func:`remove_stale_temporaries` can clear those left by a process that was
killed without touching the files of a writer that is still running.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import OutputError

# Longest path component most file systems accept, in bytes.
NAME_MAX = 255
_TEMPORARY = re.compile(r"^\.(?P<stem>.*)\.(?P<pid>\d+)\.[^.]+\.tmp(?P<suffix>\.[^.]*)?$")


def _temporary_sibling(target: Path) -> Path:
    """Create (and close) an empty temporary file next to ``target``."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(
            prefix=f".{target.stem}.{os.getpid()}.", suffix=f".tmp{target.suffix}", dir=target.parent
        )
    except OSError as exc:
        raise OutputError(f"cannot write into {target.parent}: {exc.strerror}") from exc
    os.close(fd)
    return Path(name)


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path to write; rename it onto ``target`` on success.

    The temporary path keeps ``target``'s suffix, so format-sniffing writers
    (USD, OpenImageIO, soundfile) pick the right format. On any exception the
    temporary file is removed and ``target`` is left untouched.

    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "hello.txt"
    >>> with atomic_path(out) as tmp:
    ...     _ = tmp.write_text("hi")
    >>> out.read_text()
    'hi'
    """
    target = Path(target)
    _refuse_folder(target)
    tmp = _temporary_sibling(target)
    try:
        yield tmp
        _move_into_place(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _refuse_folder(target: Path) -> None:
    if target.is_dir():
        raise OutputError(f"{target} is a folder; give the name of a file to write")


def _move_into_place(tmp: Path, target: Path) -> None:
    """Rename the finished temporary file onto ``target``, keeping the permissions of a file it replaces."""
    try:
        if target.exists():
            # Keep the permissions a person gave the file being replaced.
            os.chmod(tmp, target.stat().st_mode & 0o7777)
        else:
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except OSError as exc:
        _refuse_folder(target)  # a folder made there meanwhile
        raise OutputError(f"cannot write {target}: {exc.strerror}") from exc


@contextlib.contextmanager
def atomic_open(target: str | os.PathLike[str], mode: str = "w", **kwargs: object) -> Iterator[IO]:
    """Open a file for writing that appears at ``target`` only when closed cleanly."""
    if not any(flag in mode for flag in "wx"):
        raise ValueError(f"atomic_open writes new files; got mode {mode!r}")
    with atomic_path(target) as tmp:
        with open(tmp, mode.replace("x", "w"), **kwargs) as handle:  # type: ignore[call-overload]
            yield handle
            handle.flush()
            os.fsync(handle.fileno())


def atomic_write_text(target: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``target`` atomically and return the path."""
    with atomic_open(target, "w", encoding="utf-8") as handle:
        handle.write(text)
    return Path(target)


def atomic_write_bytes(target: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``target`` atomically and return the path."""
    with atomic_open(target, "wb") as handle:
        handle.write(data)
    return Path(target)


def check_output_path(path: str | os.PathLike[str], *, folder: bool) -> Path:
    """Refuse an output path with a component over 255 bytes, or of the wrong kind (file vs folder)."""
    path = Path(path)
    for part in path.parts:
        size = len(part.encode("utf-8", "surrogateescape"))
        if size > NAME_MAX:
            raise OutputError(f"output path component {part[:40]}... is {size} bytes; file names are limited to {NAME_MAX} bytes")
    if folder and path.exists() and not path.is_dir():
        raise OutputError(f"{path} is a file; give a folder to write into")
    if not folder and path.is_dir():
        raise OutputError(f"{path} is a folder; give a file name to write (for example {path / 'out.wav'})")
    return path


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary files in ``folder`` whose writing process no longer runs.

    A process killed in the middle of :func:`atomic_path` leaves its
    temporary sibling behind (the target itself is untouched). Every writer
    of a shot folder calls this first; files of live writers are kept.

    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / ".edits.999999999.abc.tmp.usda").write_text("left by a killed writer")
    >>> [p.name for p in remove_stale_temporaries(folder)]
    ['.edits.999999999.abc.tmp.usda']
    """
    removed: list[Path] = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for entry in entries:
        match = _TEMPORARY.match(entry.name)
        if match and not _process_alive(int(match["pid"])):
            with contextlib.suppress(OSError):
                entry.unlink()
                removed.append(entry)
    return removed


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):
        return False
    except PermissionError:  # alive, owned by another user
        return True
    return True


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current
