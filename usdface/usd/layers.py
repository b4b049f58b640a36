"""Saving and opening USD layers safely.

USD's own ``Save``/``Export`` writes in place; :func:`save_layer` exports to
a temporary sibling and renames it over the target, so a crash never leaves
a half-written layer, and readers of the old file are never disturbed.
"""

from __future__ import annotations

import os
from pathlib import Path

from pxr import Sdf, Tf, Usd

from ..errors import OutputError, StageError
from ..fileio import atomic_path, atomic_write_text


def save_layer(layer: Sdf.Layer, path: str | os.PathLike[str] | None = None) -> Path:
    """Write ``layer`` to ``path`` (default: its own file) atomically."""
    if path is None and not layer.realPath:
        raise OutputError(f"layer {layer.identifier} has no file to save to")
    target = Path(path if path is not None else layer.realPath)
    with atomic_path(target) as tmp:
        if not layer.Export(str(tmp)):
            raise OutputError(f"USD could not write {target}")
    _reload_if_open(target)
    return target


def save_layer_text(text: str, path: str | os.PathLike[str]) -> Path:
    """Write a ``.usda`` layer's text to ``path`` atomically, as :func:`save_layer` writes a layer."""
    target = atomic_write_text(path, text)
    _reload_if_open(target)
    return target


def _reload_if_open(target: Path) -> None:
    # Layers already open on this file (the one just saved, or one held by
    # another stage in this process) would otherwise keep serving the old content.
    opened = Sdf.Layer.Find(str(target.resolve()))
    if opened is not None:
        opened.Reload(force=True)


def open_stage(path: str | os.PathLike[str], load: Usd.Stage.InitialLoadSet = Usd.Stage.LoadAll) -> Usd.Stage:
    """Open a stage from disk, turning USD's failures into :class:`StageError`."""
    path = Path(path)
    if not path.is_file():
        raise StageError(f"no USD file at {path}")
    try:
        stage = Usd.Stage.Open(str(path), load)
    except Tf.ErrorException as exc:
        raise StageError(f"cannot open {path} as USD: {usd_error_summary(exc)}") from exc
    if stage is None:
        raise StageError(f"cannot open {path} as USD")
    return stage


def check_sublayers(stage: Usd.Stage) -> None:
    """Raise :class:`StageError` naming the first sublayer of the root that did not load.

    USD composes a stage without a sublayer it cannot read and only prints a
    warning; usdface refuses such a stage, so an unreadable ``edits.usda``
    is reported instead of being silently skipped (and later overwritten).
    """
    root = stage.GetRootLayer()
    loaded = {layer.identifier for layer in stage.GetLayerStack(includeSessionLayers=False)}
    for sublayer in root.subLayerPaths:
        identifier = Sdf.ComputeAssetPathRelativeToLayer(root, sublayer)
        if identifier in loaded or Sdf.Layer.Find(identifier) in stage.GetLayerStack(includeSessionLayers=False):
            continue
        try:
            layer = Sdf.Layer.FindOrOpen(identifier)
        except Tf.ErrorException as exc:
            raise StageError(f"{identifier} (a sublayer of {root.realPath}) is not readable USD: {usd_error_summary(exc)}") from exc
        if layer is None:
            raise StageError(f"{identifier} (a sublayer of {root.realPath}) is missing or not readable USD")


def usd_error_summary(exc: Tf.ErrorException) -> str:
    """The first useful line of a USD error (its full text spans many lines)."""
    for line in str(exc).splitlines():
        line = line.strip()
        if " : " in line and line.startswith("Error in"):
            line = line.split(" : ", 1)[1]
        if line:
            return line.strip("'")[:300]
    return "unreadable"
