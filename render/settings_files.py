"""Render settings kept as TOML data: shipped under ``render/<folder>/`` or given as a file."""

from __future__ import annotations

import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from usdface.errors import RenderSettingsError


def shipped(folder: str) -> list[str]:
    """Names of the TOML files shipped in ``render/<folder>/``."""
    entries = (resources.files("usdface.render") / folder).iterdir()
    return sorted(entry.name.removesuffix(".toml") for entry in entries if entry.name.endswith(".toml"))


def read_settings(folder: str, name_or_path: str | os.PathLike[str], kind: str) -> tuple[str, dict[str, Any]]:
    """(name, parsed TOML) of a shipped ``kind`` (look, light rig) by name, or of a TOML file by path."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        if not path.is_file():
            raise RenderSettingsError(f"no {kind} file at {path}")
        name, text = path.stem, path.read_text(encoding="utf-8")
    else:
        entry = resources.files("usdface.render") / folder / f"{name_or_path}.toml"
        if not entry.is_file():
            raise RenderSettingsError(f"unknown {kind} {str(name_or_path)!r}; shipped: {', '.join(shipped(folder))}")
        name, text = str(name_or_path), entry.read_text(encoding="utf-8")
    try:
        return name, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RenderSettingsError(f"{kind} {name!r} is not valid TOML: {exc}") from exc
