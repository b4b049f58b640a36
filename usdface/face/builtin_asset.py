"""The built-in face asset, authored once per installation and copied into each shot.

Each built-in variant's face asset (:func:`~usdface.face.builtin.builtin_face`
written by :func:`~usdface.face.authoring.write_face_asset`) is kept in the
user cache folder under a key that changes with everything its bytes depend
on: the code and data the head is generated and authored from, and the
numpy and USD versions. :func:`place_builtin_face` copies it into a shot
(a few milliseconds, where authoring takes most of a second), so a shot stays
self-contained and whatever saves one shot's face changes no other shot nor
the cache; a cache entry that was changed in place anyway is noticed by its
stamp and authored again.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from dataclasses import replace
from importlib import resources
from pathlib import Path

from pxr import Sdf

from ..cache import file_entry, place_file, store_file
from ..usd.shot import FaceAssetInfo, inspect_face_asset, remember_face_asset
from .builtin_key import model_cache_key

log = logging.getLogger(__name__)

#: What the asset's bytes depend on beyond the built-in face model (whose own cache key covers its code and data).
_SOURCES = ("builtin_asset.py", "authoring.py")
_DATA_FILES = ("builtin_variants.toml",)
SUFFIX = ".usdc"


def asset_key(variant: int) -> str:
    """The cache key of a variant's face asset (changes with its code, data, numpy and USD)."""
    import numpy
    from pxr import Usd

    digest = hashlib.sha1(f"{variant}\0{numpy.__version__}\0{Usd.GetVersion()}\0{model_cache_key()}".encode())
    here = Path(__file__).parent
    for name in _SOURCES:
        digest.update((here / name).read_bytes())
    data = resources.files("usdface.face") / "data"
    for name in _DATA_FILES:
        digest.update((data / name).read_bytes())
    return f"face-builtin-{variant}-{digest.hexdigest()[:20]}"


def builtin_face_asset(variant: int) -> Path | None:
    """The cached face asset of built-in ``variant``, authored first when missing or changed.

    None when the cache folder cannot be written.
    """
    return _builtin_face_asset(variant, asset_key(variant))


def _builtin_face_asset(variant: int, key: str) -> Path | None:
    cached = file_entry(key, SUFFIX)
    if cached is not None:
        return cached
    from .authoring import write_face_asset
    from .builtin import builtin_face

    model = builtin_face(variant)
    log.info("authoring the built-in face %d into the cache", variant)
    return store_file(key, SUFFIX, lambda temporary: write_face_asset(model, temporary))


def place_builtin_face(variant: int, target: str | os.PathLike[str]) -> Path:
    """Put built-in ``variant``'s face asset at ``target`` (copied from the cache); returns ``target``.

    Where the cache cannot be written the asset is authored at ``target``
    directly. Either way ``target`` appears atomically. The copy's
    inspection (:func:`~usdface.usd.shot.inspect_face_asset`) is the cached
    asset's, kept in the cache beside it, so the shot does not inspect it again.
    """
    key = asset_key(variant)
    cached = _builtin_face_asset(variant, key)
    if cached is None:
        from .authoring import write_face_asset
        from .builtin import builtin_face

        return write_face_asset(builtin_face(variant), target)
    target = place_file(cached, target)
    _reload_if_open(target)
    remember_face_asset(replace(cached_inspection(key, cached), path=target))
    return target


def cached_inspection(key: str, cached: Path) -> FaceAssetInfo:
    """The inspection of ``cached``, the built-in face asset cached under ``key``: kept in the cache, made when missing."""
    key = f"{key}-inspection"
    entry = file_entry(key, ".json")
    if entry is not None:
        try:
            fields = json.loads(entry.read_text(encoding="utf-8"))
            return FaceAssetInfo(cached, Sdf.Path(fields["root"]), Sdf.Path(fields["skeleton"]), fields["up_axis"],
                                 fields["meters_per_unit"])
        except (OSError, ValueError, KeyError, TypeError):
            log.info("inspecting %s again: its cached inspection cannot be read", cached)
    info = inspect_face_asset(cached)
    fields = {"root": str(info.root), "skeleton": str(info.skeleton), "up_axis": info.up_axis, "meters_per_unit": info.meters_per_unit}
    store_file(key, ".json", lambda temporary: temporary.write_text(json.dumps(fields) + "\n", encoding="utf-8"))
    return info


def _reload_if_open(path: Path) -> None:
    """A layer this process already opened at ``path`` serves the file now there."""
    opened = Sdf.Layer.Find(str(path.resolve()))
    if opened is not None:
        opened.Reload(force=True)
