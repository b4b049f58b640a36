"""Contact sheets: a grid of frame previews, each labelled with its frame number and active viseme."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from usdface.errors import OutputError

from .exr import read_exr, read_exr_attributes
from .preview import draw_label, frame_preview, write_image

VISEMES_ATTRIBUTE = "usdface:visemes"
GAP = 4
#: Label text height and the band it sits on under each tile, in pixels of the sheet (readable at 100%).
LABEL_SIZE = 22
LABEL_BAND = 33


def choose_frames(visemes: Mapping[int, str], max_tiles: int = 24) -> list[int]:
    """Frames worth a tile: the first frame of each run of the same visemes, thinned evenly to ``max_tiles``.

    ``visemes`` maps each rendered frame to its active visemes (``""`` for
    silence).

    >>> choose_frames({1: "", 2: "MBP", 3: "MBP", 4: "AA", 5: "AA", 6: ""})
    [1, 2, 4, 6]
    >>> choose_frames({f: "AA" for f in range(10)})
    [0]
    """
    if max_tiles < 1:
        raise OutputError("a contact sheet needs at least one tile")
    frames = sorted(visemes)
    changes = [frame for i, frame in enumerate(frames) if i == 0 or visemes[frame] != visemes[frames[i - 1]]]
    if len(changes) <= max_tiles:
        return changes
    picks = np.linspace(0, len(changes) - 1, max_tiles).round().astype(int)
    return [changes[i] for i in sorted(set(picks.tolist()))]


def tile_label(frame: int, visemes: str) -> str:
    """``'f0012  AA'``, or ``'f0012  sil'`` when no viseme is active.

    >>> tile_label(12, "AA,MBP")
    'f0012  AA MBP'
    >>> tile_label(3, "")
    'f0003  sil'
    """
    return f"f{frame:04d}  {visemes.replace(',', ' ') if visemes else 'sil'}"


def layout(tiles: Sequence[np.ndarray], columns: int, background: int = 24) -> np.ndarray:
    """Tiles (equal-sized uint8 RGB) in a grid of ``columns``, ``GAP`` pixels apart."""
    if not tiles:
        raise OutputError("no frames for the contact sheet")
    height, width = tiles[0].shape[:2]
    columns = max(1, min(columns, len(tiles)))
    rows = math.ceil(len(tiles) / columns)
    sheet = np.full((rows * height + (rows + 1) * GAP, columns * width + (columns + 1) * GAP, 3), background, np.uint8)
    for index, tile in enumerate(tiles):
        row, column = divmod(index, columns)
        y, x = GAP + row * (height + GAP), GAP + column * (width + GAP)
        sheet[y : y + height, x : x + width] = tile
    return sheet


def _shrink(rgb: np.ndarray, width: int) -> np.ndarray:
    """``rgb`` resized to ``width`` pixels wide (kept as is when already narrower)."""
    if rgb.shape[1] <= width:
        return rgb
    import OpenImageIO as oiio
    from OpenImageIO import ImageBufAlgo

    height = max(1, round(rgb.shape[0] * width / rgb.shape[1]))
    resized = ImageBufAlgo.resize(oiio.ImageBuf(rgb.astype(np.float32) / 255.0), roi=oiio.ROI(0, width, 0, height, 0, 1, 0, 3))
    pixels = resized.get_pixels(oiio.FLOAT)
    if pixels is None:
        raise OutputError(f"cannot resize a frame to {width}x{height} for the contact sheet: {resized.geterror()}")
    return np.clip(np.rint(pixels * 255.0), 0, 255).astype(np.uint8)


def write_contact_sheet(
    exr_paths: Mapping[int, str | os.PathLike[str]],
    out_path: str | os.PathLike[str],
    backdrop: Sequence[float],
    frames: Sequence[int] | None = None,
    transform: str = "aces",
    max_tiles: int = 24,
    tile_width: int = 320,
    columns: int = 6,
) -> Path:
    """A contact sheet of rendered frames (``frames``, or :func:`choose_frames`) as PNG or JPEG."""
    visemes = {frame: str(read_exr_attributes(path).get(VISEMES_ATTRIBUTE, "")) for frame, path in exr_paths.items()}
    chosen = list(frames) if frames is not None else choose_frames(visemes, max_tiles)
    missing = [frame for frame in chosen if frame not in exr_paths]
    if missing:
        raise OutputError(f"frames {', '.join(map(str, missing))} have no EXR for the contact sheet")
    tiles = []
    for frame in chosen:
        preview = _shrink(frame_preview(read_exr(exr_paths[frame]), backdrop, transform), tile_width)
        tiles.append(labelled_tile(preview, tile_label(frame, visemes[frame])))
    return write_image(out_path, layout(tiles, columns))


def labelled_tile(rgb: np.ndarray, text: str) -> np.ndarray:
    """``rgb`` with a label band added below it (so the label never hides the chin), text 22 px high."""
    band = np.zeros((LABEL_BAND, rgb.shape[1], 3), np.uint8)
    return draw_label(np.concatenate([rgb, band]), text, size=LABEL_SIZE)
