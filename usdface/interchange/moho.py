"""MOHO (Anime Studio) switch data (``.dat``): the mouth to switch to, frame by frame.

The layout MOHO's switch layers read, as Rhubarb Lip Sync 1.14 writes it
(``--exportFormat dat``): a first line ``MohoSwitch1``, then
one ``<frame> <mouth>`` line where each mouth starts, and a closing line
with the rest mouth at the end of the track. Frames are counted as Rhubarb
counts them: a cue at ``t`` seconds starts on frame ``1 + floor(fps * t)``
(time 0 is frame 1), and the closing line is on the end's frame, or one
frame later when that frame is already keyed. When two cues start on one
frame, a track of Rhubarb shapes keeps the first, as Rhubarb does (so the
same cues give Rhubarb's file); other tracks give the frame to the later
cue, so that a sliver of rest before a word does not hide its first mouth.

Mouths are the Preston Blair names (AI, E, O, U, WQ, L, MBP, FV, etc,
rest), the names of the switch layer's sub-layers. A track of Rhubarb
shapes gets Rhubarb's own names for them (``--datUsePrestonBlair``: A MBP,
B etc, C E, D AI, E O, F U, G FV, H L, X rest); other tracks go through
:func:`usdface.visemes.convert`. ``to_dat(track, mouths="rhubarb")`` writes
Rhubarb's shape letters instead, as Rhubarb does by default. Export only:
a Rhubarb result imports from its TSV, JSON or XML, which keep its times.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from ..errors import OptionError
from ..visemes import sets
from .model import Cue, ShotTrack

HEADER = "MohoSwitch1"
SET = "preston_blair"
RHUBARB_SET = "rhubarb"
#: Rhubarb's Preston Blair name for each of its shapes (its ``--datUsePrestonBlair`` table).
RHUBARB_PRESTON_BLAIR = {"A": "MBP", "B": "etc", "C": "E", "D": "AI", "E": "O", "F": "U", "G": "FV", "H": "L", "X": "rest"}
#: Rhubarb's time base (centiseconds a second); times on it are numbered with Rhubarb's own arithmetic.
CENTISECONDS = 100
#: Slack (in frames) for times off that base, so a time on a frame boundary stays on its frame.
FRAME_SLACK = 1e-9


def frame_number(time: float, fps: float) -> int:
    """The MOHO frame a cue starting at ``time`` seconds is keyed on: ``1 + floor(fps * time)``.

    A time on Rhubarb's centisecond base is numbered in binary floating point
    exactly as Rhubarb numbers it, so at 25, 30 and 60 fps a few times on a
    frame boundary land on the frame before (4.10 s at 30 fps is frame 123),
    as in Rhubarb's files. Other times keep a frame boundary's frame.
    """
    centiseconds = round(time * CENTISECONDS)
    if abs(time * CENTISECONDS - centiseconds) < 1e-7:
        return 1 + math.floor(fps * (centiseconds / CENTISECONDS))  # Rhubarb's arithmetic, step for step
    return 1 + math.floor(fps * time + FRAME_SLACK)


def _mouth_cues(track: ShotTrack, mouths: str) -> tuple[list[Cue], str]:
    """The track's cues named in ``mouths`` with touching equal mouths joined, and the rest mouth."""
    if mouths == SET and track.viseme_set == RHUBARB_SET:
        cues = [replace(cue, viseme=RHUBARB_PRESTON_BLAIR[cue.viseme]) for cue in track.cues(RHUBARB_SET)]
    elif mouths in (SET, RHUBARB_SET):
        cues = track.cues(mouths)
    else:
        raise OptionError(f"MOHO mouths are {SET!r} or {RHUBARB_SET!r} names; got {mouths!r}")
    joined: list[Cue] = []
    for cue in cues:
        if joined and joined[-1].viseme == cue.viseme:
            joined[-1] = replace(joined[-1], end=cue.end)
        else:
            joined.append(cue)
    return joined, sets.viseme_set(mouths).rest


def to_dat(track: ShotTrack, mouths: str = SET) -> str:
    """The switch data of the track at the shot's fps, as Rhubarb writes it.

    ``mouths`` names the mouths: ``"preston_blair"`` (the default, Rhubarb's
    ``--datUsePrestonBlair``) or ``"rhubarb"`` (Rhubarb's shape letters).
    """
    cues, rest = _mouth_cues(track, mouths)
    keys = _keys(cues, track.fps, first_wins=track.viseme_set == RHUBARB_SET)
    last = keys[-1][0] if keys else 0
    end = frame_number(track.duration, track.fps)
    keys.append((end + 1 if end == last else end, rest))
    return "\n".join([HEADER, *(f"{frame} {mouth}" for frame, mouth in keys)]) + "\n"


def _keys(cues: list[Cue], fps: float, first_wins: bool) -> list[tuple[int, str]]:
    """``(frame, mouth)`` where each cue starts; of two cues on one frame the first or the later one."""
    keys: list[tuple[int, str]] = []
    for cue in cues:
        frame = frame_number(cue.start, fps)
        if keys and keys[-1][0] == frame:
            if first_wins:
                continue  # Rhubarb: the cue keyed before holds this frame
            keys.pop()
        if first_wins or not keys or keys[-1][1] != cue.viseme:
            keys.append((frame, cue.viseme))
    return keys


def export_dat(shot: Path) -> bytes:
    """The registry's exporter."""
    return to_dat(ShotTrack.from_shot(shot)).encode()
