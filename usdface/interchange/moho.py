"""MOHO (Anime Studio) switch data (``.dat``): the mouth to switch to, frame by frame.

The layout is the one Papagayo exports for MOHO's switch layers: a first
line ``MohoSwitch1``, then one ``<frame> <mouth>`` line wherever the mouth
changes. MOHO counts frames from 1, so time 0 is frame 1; mouths are the
Preston Blair names (AI, E, O, U, WQ, L, MBP, FV, etc, rest), the names of
the switch layer's sub-layers. Export only: MOHO reads these files, no tool
writes them for usdface to read.
"""

from __future__ import annotations

from pathlib import Path

from .model import ShotTrack

HEADER = "MohoSwitch1"
SET = "preston_blair"


def to_dat(track: ShotTrack) -> str:
    """The switch data of the track at the shot's fps."""
    lines = [HEADER]
    keys: list[tuple[int, str]] = []
    for cue in track.cues(SET):
        frame = round(cue.start * track.fps) + 1
        if keys and keys[-1][0] == frame:
            keys[-1] = (frame, cue.viseme)
            if len(keys) > 1 and keys[-2][1] == cue.viseme:
                keys.pop()
        elif not keys or keys[-1][1] != cue.viseme:
            keys.append((frame, cue.viseme))
    lines += [f"{frame} {mouth}" for frame, mouth in keys]
    return "\n".join(lines) + "\n"


def export_dat(shot: Path) -> bytes:
    """The registry's exporter."""
    return to_dat(ShotTrack.from_shot(shot)).encode()
