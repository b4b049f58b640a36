"""Photographs for PhotoFit: image files read as upright 8-bit RGB, or RGB arrays checked."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import InputFileError


def read_photo(path: str | os.PathLike[str]) -> np.ndarray:
    """An image file as (h, w, 3) 8-bit RGB; :class:`InputFileError` when it is missing, unreadable or not an image."""
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"no photograph at {path}")
    try:
        with path.open("rb"):
            pass
    except OSError as exc:
        raise InputFileError(f"cannot read photograph {path}: {exc.strerror}") from exc
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise InputFileError(f"{path} is not an image OpenImageIO can read: {oiio.geterror() or 'unknown format'}")
    try:
        orientation = image.spec().get_int_attribute("Orientation", 1)
        pixels = image.read_image(oiio.UINT8)
        message = image.geterror()
    finally:
        image.close()
    if pixels is None or getattr(pixels, "size", 0) == 0:
        raise InputFileError(f"cannot decode photograph {path}: {message or 'no pixels'}")
    pixels = np.asarray(pixels, dtype=np.uint8)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.shape[2] == 1:
        pixels = np.repeat(pixels, 3, axis=2)
    return np.ascontiguousarray(upright(pixels[:, :, :3], orientation))


def upright(pixels: np.ndarray, orientation: int) -> np.ndarray:
    """An image turned as its EXIF orientation (1-8) says it is to be shown.

    >>> a = np.arange(6).reshape(2, 3, 1)
    >>> upright(a, 6)[..., 0].tolist()  # stored turned 90° anticlockwise: shown turned back clockwise
    [[3, 0], [4, 1], [5, 2]]
    """
    turns = {
        2: lambda a: a[:, ::-1],
        3: lambda a: a[::-1, ::-1],
        4: lambda a: a[::-1],
        5: lambda a: a.transpose(1, 0, 2),
        6: lambda a: np.rot90(a, -1),
        7: lambda a: a[::-1, ::-1].transpose(1, 0, 2),
        8: lambda a: np.rot90(a, 1),
    }
    return turns[orientation](pixels) if orientation in turns else pixels


def as_image(photo: str | os.PathLike[str] | np.ndarray) -> np.ndarray:
    """A photograph given as a file (:func:`read_photo`) or an (h, w, 3) array, as contiguous 8-bit RGB."""
    if isinstance(photo, np.ndarray):
        image = np.asarray(photo)
        if image.ndim != 3 or image.shape[2] < 3 or image.shape[0] < 16 or image.shape[1] < 16:
            raise InputFileError(f"a photograph must be an (h, w, 3) RGB array, got shape {image.shape}")
        return np.ascontiguousarray(image[:, :, :3].astype(np.uint8))
    return read_photo(photo)
