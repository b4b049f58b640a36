"""Optional denoising with Intel Open Image Denoise (the ``pyoidn`` package).

The beauty is denoised with the albedo and normal AOVs as guides. It only
helps when pixel samples are uncorrelated, which is why the film uses a box
pixel filter. Without ``pyoidn`` installed, rendering goes on undenoised
with one logged warning.
"""

from __future__ import annotations

import functools
import importlib.util
import logging

import numpy as np

log = logging.getLogger(__name__)


@functools.cache
def denoiser_available() -> bool:
    """Whether ``pyoidn`` is installed (warns once when it is not)."""
    if importlib.util.find_spec("pyoidn") is None:
        log.warning("pyoidn is not installed: frames are not denoised (pip install pyoidn)")
        return False
    return True


def denoise(color: np.ndarray, albedo: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The denoised linear HDR ``color`` (h, w, 3), guided by ``albedo`` and ``normal`` (h, w, 3)."""
    import pyoidn

    return pyoidn.denoise(
        np.ascontiguousarray(color, dtype=np.float32),
        np.ascontiguousarray(np.clip(albedo, 0.0, 1.0), dtype=np.float32),
        np.ascontiguousarray(np.clip(normal, -1.0, 1.0), dtype=np.float32),
        hdr=True,
    )
