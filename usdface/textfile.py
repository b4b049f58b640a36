"""Reading the text files people give usdface (transcripts, manifests).

Text is decoded by its byte-order mark (UTF-8, UTF-16 or UTF-32 with a BOM)
and otherwise as strict UTF-8; anything else is refused with the offset of
the first bad byte rather than guessed at.
"""

from __future__ import annotations

import codecs
import os
from pathlib import Path

from .errors import InputFileError, InputLimitError
from .fileio import NAME_MAX

# Longest text that is tried as a file name before it is taken as the text itself.
PATH_MAX = 4096

_BOMS = (
    (codecs.BOM_UTF32_LE, "utf-32"),
    (codecs.BOM_UTF32_BE, "utf-32"),
    (codecs.BOM_UTF8, "utf-8-sig"),
    (codecs.BOM_UTF16_LE, "utf-16"),
    (codecs.BOM_UTF16_BE, "utf-16"),
)


def decode_text(data: bytes, source: str = "text") -> str:
    """Decode ``data`` by its BOM, else as UTF-8; :class:`InputFileError` names the bad byte.

    >>> decode_text("héllo".encode("utf-16"))
    'héllo'
    >>> decode_text(b"caf\\xe9")
    Traceback (most recent call last):
    ...
    usdface.errors.InputFileError: text is not UTF-8 (byte 0xe9 at offset 3) and has no byte-order mark; save it as UTF-8
    """
    for bom, encoding in _BOMS:
        if data.startswith(bom):
            try:
                return data.decode(encoding)
            except UnicodeDecodeError as exc:
                raise InputFileError(f"{source} starts with a {encoding} byte-order mark but is not valid {encoding}: {exc.reason}") from exc
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(
            f"{source} is not UTF-8 (byte 0x{data[exc.start]:02x} at offset {exc.start}) and has no byte-order mark; save it as UTF-8"
        ) from exc


def read_text_file(path: str | os.PathLike[str], max_bytes: int | None = None) -> str:
    """The text of a file, decoded like :func:`decode_text`, at most ``max_bytes`` long."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if max_bytes is not None and size > max_bytes:
            raise InputLimitError(f"{path} is {size:,} bytes; text files are limited to {max_bytes:,} bytes")
        data = path.read_bytes()
    except OSError as exc:
        raise InputFileError(f"cannot read {path}: {exc.strerror}") from exc
    return decode_text(data, str(path))


def existing_file(value: str) -> Path | None:
    """``value`` as a path if it names an existing file, else ``None``; never raises.

    Text that cannot be a path (too long, several lines, a NUL) is not tried,
    so a paragraph given as text is never mistaken for a file name.

    >>> existing_file("x" * 10_000) is None
    True
    """
    if not value or len(value.encode("utf-8", "surrogateescape")) > PATH_MAX or "\n" in value or "\0" in value:
        return None
    if any(len(part.encode("utf-8", "surrogateescape")) > NAME_MAX for part in Path(value).parts):
        return None
    try:
        candidate = Path(value)
        return candidate if candidate.is_file() else None
    except (OSError, ValueError):
        return None


def text_or_file(value: str, max_bytes: int | None = None) -> str:
    """The text of the file ``value`` names, or ``value`` itself when it names no file."""
    path = existing_file(value)
    return read_text_file(path, max_bytes) if path is not None else value
