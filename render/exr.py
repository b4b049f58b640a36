"""Multi-channel EXR frames through OpenImageIO, written atomically on a background thread.

Each channel has its own pixel format (half for colour, float for depth and
IDs), the file is zip-compressed, and custom header attributes carry the
frame's metadata. Mitsuba's own ``write_bitmap``/``write_async`` are not
used: their asynchronous writes can stay empty until exit and deadlock a
later write (mitsuba3 #1028, #299).
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usdface.errors import InputFileError, OutputError
from usdface.fileio import atomic_path

log = logging.getLogger(__name__)

COLOR_SPACE = "lin_rec709_scene"


@dataclass(frozen=True)
class Channel:
    """One image channel: its EXR name, pixel format (``half`` or ``float``) and (height, width) pixels."""

    name: str
    format: str
    pixels: np.ndarray


def smpte_timecode(frame: int, fps: float) -> tuple[int, int]:
    """OpenImageIO's ``smpte:TimeCode`` value (BCD hh:mm:ss:ff, user bits 0) of ``frame`` at ``fps``.

    >>> hex(smpte_timecode(36, 24)[0])
    '0x112'
    >>> timecode_text(smpte_timecode(24 * 3661 + 5, 24))
    '01:01:01:05'
    """
    rate = max(int(round(fps)), 1)
    frames, seconds = frame % rate, frame // rate
    hours, minutes, secs = (seconds // 3600) % 24, (seconds // 60) % 60, seconds % 60
    packed = 0
    for value in (hours, minutes, secs, frames):
        packed = (packed << 8) | ((value // 10) << 4) | (value % 10)
    return packed, 0


def timecode_text(timecode: Sequence[int]) -> str:
    """``hh:mm:ss:ff`` of an ``smpte:TimeCode`` value."""
    packed = int(timecode[0])
    fields = [(packed >> shift) & 0xFF for shift in (24, 16, 8, 0)]
    return ":".join(f"{(f >> 4) * 10 + (f & 0xF):02d}" for f in fields)


def write_exr(path: str | os.PathLike[str], channels: Sequence[Channel], attributes: Mapping[str, Any]) -> Path:
    """Write ``channels`` with header ``attributes`` to ``path`` atomically.

    Attribute values may be int, float, str, a ``(numerator, denominator)``
    pair for ``FramesPerSecond``, or an ``smpte:TimeCode`` pair.
    """
    import OpenImageIO as oiio

    if not channels:
        raise OutputError("an EXR needs at least one channel")
    shape = channels[0].pixels.shape
    for channel in channels:
        if channel.pixels.shape != shape or len(shape) != 2:
            raise OutputError(f"channel {channel.name} is {channel.pixels.shape}; every channel must be {shape} (height, width)")
        if channel.format not in ("half", "float"):
            raise OutputError(f"channel {channel.name}: format must be half or float, not {channel.format!r}")
    height, width = shape
    spec = oiio.ImageSpec(width, height, len(channels), oiio.FLOAT)
    spec.channelnames = tuple(channel.name for channel in channels)
    spec.channelformats = tuple(oiio.HALF if channel.format == "half" else oiio.FLOAT for channel in channels)
    spec.attribute("compression", "zip")
    spec.attribute("oiio:ColorSpace", COLOR_SPACE)
    for name, value in attributes.items():
        _set_attribute(oiio, spec, name, value)
    pixels = np.ascontiguousarray(np.stack([channel.pixels for channel in channels], axis=-1), dtype=np.float32)
    target = Path(path)
    with atomic_path(target) as tmp:
        output = oiio.ImageOutput.create(str(tmp))
        if output is None:
            raise OutputError(f"OpenImageIO cannot write EXR files: {oiio.geterror()}")
        try:
            if not output.open(str(tmp), spec) or not output.write_image(pixels):
                raise OutputError(f"cannot write {target}: {output.geterror()}")
        finally:
            output.close()
    return target


def _set_attribute(oiio: Any, spec: Any, name: str, value: Any) -> None:
    if name == "FramesPerSecond":
        spec.attribute(name, oiio.TypeDesc("rational"), tuple(int(v) for v in value))
    elif name == "smpte:TimeCode":
        spec.attribute(name, oiio.TypeDesc("timecode"), tuple(int(v) for v in value))
    elif isinstance(value, bool):
        spec.attribute(name, int(value))
    elif isinstance(value, (int, float, str)):
        spec.attribute(name, value)
    else:
        raise OutputError(f"EXR attribute {name}: unsupported value {value!r}")


@dataclass(frozen=True)
class ExrImage:
    """An EXR read back: channel pixels by name, per-channel formats and header attributes."""

    channels: dict[str, np.ndarray]
    formats: dict[str, str]
    attributes: dict[str, Any]

    def stack(self, names: Sequence[str]) -> np.ndarray:
        """The named channels as one (height, width, len(names)) float32 array."""
        missing = [name for name in names if name not in self.channels]
        if missing:
            raise InputFileError(f"the EXR has no channel(s) {', '.join(missing)}")
        return np.stack([self.channels[name] for name in names], axis=-1)


def read_exr(path: str | os.PathLike[str]) -> ExrImage:
    """Read every channel of an EXR (as float32) and its header attributes."""
    import OpenImageIO as oiio

    source = oiio.ImageInput.open(str(path))
    if source is None:
        raise InputFileError(f"cannot read {path}: {oiio.geterror()}")
    try:
        spec = source.spec()
        pixels = source.read_image(oiio.FLOAT)
        if pixels is None:
            raise InputFileError(f"cannot read the pixels of {path}: {source.geterror()}")
    finally:
        source.close()
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    names = list(spec.channelnames)
    formats = [str(f) for f in spec.channelformats] or [str(spec.format)] * len(names)
    attributes = {attribute.name: attribute.value for attribute in spec.extra_attribs}
    return ExrImage(
        {name: pixels[..., i] for i, name in enumerate(names)},
        dict(zip(names, formats)),
        attributes,
    )


def read_exr_attributes(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Only the header attributes of an EXR (no pixels are read)."""
    import OpenImageIO as oiio

    source = oiio.ImageInput.open(str(path))
    if source is None:
        raise InputFileError(f"cannot read {path}: {oiio.geterror()}")
    try:
        return {attribute.name: attribute.value for attribute in source.spec().extra_attribs}
    finally:
        source.close()


def is_complete_exr(path: str | os.PathLike[str], required_channels: Sequence[str]) -> bool:
    """Whether ``path`` is an EXR with every required channel whose last scanline reads back.

    Reading the last chunk catches a truncated file without decoding the
    whole image, so checking a long shot for resuming stays cheap.
    """
    import OpenImageIO as oiio

    if not Path(path).is_file():
        return False
    source = oiio.ImageInput.open(str(path))
    if source is None:
        log.info("%s does not open as an image (%s); it will be rendered again", path, oiio.geterror())
        return False
    try:
        spec = source.spec()
        missing = [name for name in required_channels if name not in spec.channelnames]
        if missing:
            log.info("%s lacks channel(s) %s; it will be rendered again", path, ", ".join(missing))
            return False
        last = source.read_scanline(spec.y + spec.height - 1, spec.z, oiio.FLOAT)
        if last is None:
            log.info("%s is incomplete (%s); it will be rendered again", path, source.geterror())
            return False
        return True
    finally:
        source.close()


class ExrWriter:
    """Writes EXRs on one background thread, so I/O overlaps the next frame's render.

    At most ``max_pending`` writes wait at a time; :meth:`submit` blocks
    beyond that, so memory stays bounded when the disk is slower than the
    renderer.
    """

    def __init__(self, max_pending: int = 2) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="usdface-exr")
        self._slots = threading.BoundedSemaphore(max_pending)

    def submit(self, path: str | os.PathLike[str], channels: Sequence[Channel], attributes: Mapping[str, Any]) -> Future[Path]:
        """Queue one EXR; the future gives its path, or raises what the write raised."""
        self._slots.acquire()
        try:
            future = self._pool.submit(write_exr, path, list(channels), dict(attributes))
        except BaseException:
            self._slots.release()
            raise
        future.add_done_callback(lambda _: self._slots.release())
        return future

    def close(self) -> None:
        """Wait for every queued write, then stop the thread."""
        self._pool.shutdown(wait=True)

    def __enter__(self) -> ExrWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
