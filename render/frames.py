"""Frame ranges and output names: which frames to render, and where each goes.

A frame spec is ``all``, a single frame ``12``, a range ``1-120`` or a
comma-separated mix ``1,5,9-12``; frames are the stage's integer time codes.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

from usdface.errors import RenderSettingsError

_RANGE = re.compile(r"^(\d+)(?:-(\d+))?$")
_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def parse_frames(spec: str | Sequence[int] | None, first: int, last: int) -> tuple[int, ...]:
    """The sorted, unique frames that ``spec`` names within ``first..last``.

    >>> parse_frames("all", 0, 4)
    (0, 1, 2, 3, 4)
    >>> parse_frames("1,5,9-12", 0, 20)
    (1, 5, 9, 10, 11, 12)
    >>> parse_frames([3, 1, 3], 0, 5)
    (1, 3)
    >>> parse_frames("7-30", 0, 20)
    Traceback (most recent call last):
    ...
    usdface.errors.RenderSettingsError: frames 21-30 of '7-30' lie outside the shot's frames 0-20
    """
    if last < first:
        raise RenderSettingsError(f"the shot has no frames (first {first}, last {last})")
    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "all"):
        return tuple(range(first, last + 1))
    if isinstance(spec, str) and not spec.strip():
        raise RenderSettingsError("no frames given: use all, 12, 1-120 or 1,5,9-12")
    frames: set[int] = set()
    if isinstance(spec, str):
        for item in spec.replace(" ", "").split(","):
            match = _RANGE.match(item)
            if not match:
                raise RenderSettingsError(
                    f"cannot read frame range {item!r} in {spec!r}: use all, 12, 1-120 or 1,5,9-12"
                )
            start = int(match.group(1))
            stop = int(match.group(2)) if match.group(2) is not None else start
            if stop < start:
                raise RenderSettingsError(f"frame range {item!r} runs backwards")
            frames.update(range(start, stop + 1))
    else:
        frames.update(int(frame) for frame in spec)
    if not frames:
        raise RenderSettingsError("no frames requested")
    outside = sorted(f for f in frames if f < first or f > last)
    if outside:
        raise RenderSettingsError(
            f"frames {_describe(outside)} of {_spec_text(spec)} lie outside the shot's frames {first}-{last}"
        )
    return tuple(sorted(frames))


def _describe(frames: Sequence[int]) -> str:
    """``[1, 2, 3, 7]`` -> ``'1-3,7'``."""
    parts: list[str] = []
    start = previous = frames[0]
    for frame in [*frames[1:], None]:
        if frame is not None and frame == previous + 1:
            previous = frame
            continue
        parts.append(f"{start}-{previous}" if previous != start else f"{start}")
        if frame is not None:
            start = previous = frame
    return ",".join(parts)


def _spec_text(spec: str | Sequence[int]) -> str:
    return repr(spec) if isinstance(spec, str) else f"frames [{_describe(sorted(set(spec)))}]"


def shot_name(shot_path: str | os.PathLike[str]) -> str:
    """The name output files carry: the file's stem, or its folder's name for ``shot.usda``.

    >>> shot_name("/shots/hello/shot.usda")
    'hello'
    >>> shot_name("scene 2.usdc")
    'scene_2'
    """
    path = Path(shot_path)
    name = path.stem if path.stem != "shot" or not path.parent.name else path.parent.name
    return _UNSAFE.sub("_", name).strip("_") or "shot"


def frame_file(out_dir: str | os.PathLike[str], name: str, frame: int, suffix: str = ".exr") -> Path:
    """``OUT/<name>.####<suffix>``, the frame number zero-padded to four digits.

    >>> frame_file("out", "hello", 7).as_posix()
    'out/hello.0007.exr'
    """
    return Path(out_dir) / f"{name}.{frame:04d}{suffix}"


def frames_to_render(frames: Iterable[int], done: Iterable[int], force: bool) -> tuple[int, ...]:
    """The frames still to render: all of them with ``force``, else those not ``done``.

    >>> frames_to_render([1, 2, 3], done=[2], force=False)
    (1, 3)
    >>> frames_to_render([1, 2, 3], done=[2], force=True)
    (1, 2, 3)
    """
    finished = set() if force else set(done)
    return tuple(frame for frame in frames if frame not in finished)
