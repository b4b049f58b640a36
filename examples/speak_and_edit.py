"""Speak a line, edit its viseme track non-destructively, regenerate, and list the result.

    .venv/bin/python examples/speak_and_edit.py OUT_DIR
"""

from __future__ import annotations

import sys
from pathlib import Path

import usdface
from usdface.usd.edits import ShotEditor
from usdface.usd.shot import ShotPaths, open_shot
from usdface.usd.track_prims import read_track


def main(out_dir: Path) -> None:
    options = usdface.ShotOptions(fps=24, reduction=1)
    shot = usdface.speak("Bob's father moved five boxes.", out_dir, options=options)

    editor = ShotEditor(shot)
    closed = next(c.marker for c in editor.track().markers if c.marker.viseme == "MBP")
    editor.retime(closed.name, duration=closed.duration * 1.5, trim=True)  # hold the first closure longer
    editor.save()                                                # edits.usda only, then re-bake

    usdface.speak("Bob's father moved five boxes.", out_dir, options=options)  # regenerate: the edit stays
    paths = ShotPaths.of(shot)
    composed = read_track(open_shot(shot), generated_layer=str(paths.track.resolve()))
    for entry in composed.markers:
        m = entry.marker
        edited = "  (edited)" if entry.edited_in else ""
        print(f"{m.name:12s} {m.viseme:4s} {m.start:6.3f} {m.duration:6.3f} {' '.join(m.phonemes):8s} {m.word}{edited}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "example_shot"))
