"""Display-referred previews of linear frames: OpenColorIO display transform or plain sRGB, plus labels.

The default transform is OpenColorIO's built-in ``ocio://default`` config
(shipped inside the OpenImageIO wheel): Mitsuba's linear Rec.709 output is
its ``lin_rec709_scene`` colour space, shown through the sRGB display's
ACES 2.0 SDR view. ``srgb`` is the plain path through colour-science: clip
to [0, 1] and apply the sRGB encoding, no tone mapping. Labels use
OpenImageIO's bundled fonts.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from usdface.errors import OutputError, RenderSettingsError
from usdface.fileio import atomic_path

from .exr import COLOR_SPACE, ExrImage

OCIO_CONFIG = "ocio://default"
DISPLAY = "sRGB - Display"
VIEW = "ACES 2.0 - SDR 100 nits (Rec.709)"
TRANSFORMS = ("aces", "srgb")
FONT = "DroidSans"


def over_backdrop(rgba: np.ndarray, backdrop: Sequence[float]) -> np.ndarray:
    """Premultiplied linear RGBA composited over a linear ``backdrop`` colour -> RGB.

    >>> over_backdrop(np.array([[[0.5, 0.5, 0.5, 0.5]]]), (0.2, 0.2, 0.2)).tolist()
    [[[0.6, 0.6, 0.6]]]
    """
    alpha = rgba[..., 3:4]
    return rgba[..., :3] + (1.0 - alpha) * np.asarray(backdrop, dtype=rgba.dtype)


def to_display(linear_rgb: np.ndarray, transform: str = "aces") -> np.ndarray:
    """Linear Rec.709 (h, w, 3) -> display-referred 8-bit sRGB (h, w, 3) uint8."""
    if transform not in TRANSFORMS:
        raise RenderSettingsError(f"unknown display transform {transform!r}; choose {' or '.join(TRANSFORMS)}")
    linear_rgb = np.ascontiguousarray(np.nan_to_num(linear_rgb, nan=0.0, posinf=0.0), dtype=np.float32)
    if transform == "srgb":
        encoded = _colour().cctf_encoding(np.clip(linear_rgb, 0.0, 1.0), function="sRGB")
    else:
        import OpenImageIO as oiio
        from OpenImageIO import ImageBufAlgo

        shown = ImageBufAlgo.ociodisplay(
            oiio.ImageBuf(linear_rgb), DISPLAY, VIEW, fromspace=COLOR_SPACE, colorconfig=OCIO_CONFIG
        )
        if shown.has_error:
            raise OutputError(f"OpenColorIO display transform failed: {shown.geterror()}")
        encoded = shown.get_pixels(oiio.FLOAT)
    return np.clip(np.rint(np.asarray(encoded) * 255.0), 0, 255).astype(np.uint8)


def _colour():
    """colour-science, imported without its notices about optional SciPy/Matplotlib."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import colour
    return colour


def frame_preview(image: ExrImage, backdrop: Sequence[float], transform: str = "aces") -> np.ndarray:
    """The display-referred preview of an EXR frame (its denoised beauty when it has one)."""
    names = ("denoised.R", "denoised.G", "denoised.B") if "denoised.R" in image.channels else ("R", "G", "B")
    rgba = np.concatenate([image.stack(names), image.stack(("A",))], axis=-1)
    return to_display(over_backdrop(rgba, backdrop), transform)


def draw_label(rgb: np.ndarray, text: str, size: int | None = None) -> np.ndarray:
    """``rgb`` (uint8) with ``text`` on a dark band along its bottom edge."""
    import OpenImageIO as oiio
    from OpenImageIO import ImageBufAlgo

    height, width = rgb.shape[:2]
    size = size or max(10, min(28, height // 10))
    band = int(size * 1.5)
    buffer = oiio.ImageBuf(np.ascontiguousarray(rgb.astype(np.float32) / 255.0))
    ImageBufAlgo.fill(buffer, (0.0, 0.0, 0.0), oiio.ROI(0, width, max(0, height - band), height))
    if not ImageBufAlgo.render_text(buffer, max(2, size // 3), height - band // 3 - 1, text, size, FONT, (1.0, 1.0, 1.0)):
        raise OutputError(f"cannot draw label text with font {FONT}: {oiio.geterror()}")
    pixels = buffer.get_pixels(oiio.FLOAT)
    if pixels is None:
        raise OutputError(f"cannot read back the labelled image: {buffer.geterror()}")
    return np.clip(np.rint(pixels * 255.0), 0, 255).astype(np.uint8)


def write_image(path: str | os.PathLike[str], rgb: np.ndarray, quality: int = 92) -> Path:
    """Write an 8-bit RGB image (PNG or JPEG by suffix) atomically."""
    import OpenImageIO as oiio

    target = Path(path)
    if target.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise OutputError(f"previews are PNG or JPEG, not {target.suffix or 'no suffix'} ({target})")
    height, width = rgb.shape[:2]
    spec = oiio.ImageSpec(width, height, 3, oiio.UINT8)
    if target.suffix.lower() != ".png":
        spec.attribute("Compression", f"jpeg:{quality}")
    spec.attribute("oiio:ColorSpace", "srgb_rec709_display")
    with atomic_path(target) as tmp:
        output = oiio.ImageOutput.create(str(tmp))
        if output is None:
            raise OutputError(f"OpenImageIO cannot write {target.suffix} files: {oiio.geterror()}")
        try:
            if not output.open(str(tmp), spec) or not output.write_image(np.ascontiguousarray(rgb, dtype=np.uint8)):
                raise OutputError(f"cannot write {target}: {output.geterror()}")
        finally:
            output.close()
    return target
