"""`usdface speak` (text -> shot) as a whole process on a 5 s sentence and a 60 s text, and `usdface batch` of text rows.

- ``sentence`` / ``60 s text``: the ``usdface speak TEXT --out SHOT`` command
  of this interpreter's environment (else of the project's ``.venv``),
  start-up, imports, speech synthesis, USD writing and the bake included;
  the median of a few runs.
- ``batch``: one ``usdface batch manifest.csv --out DIR --workers 2``
  process over text rows (the lines of the sync benchmark), where start-up
  and the built-in face are paid once; run with 60 and with 240 rows, and
  the rate between the two (the extra dialogue over the extra wall time),
  which is what each further row costs once start-up is paid.

``x_realtime`` is seconds of dialogue (the length of the shot's
``dialogue.wav``) per second of wall time; ``cpu_s`` is the process tree's
user + system CPU time. Goals: >= 50x real time on the 60 s text and >= 100x
in a batch. ``quick=True`` runs the sentence only.
"""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path

import soundfile

from .bench_sync import LINES
from .harness import ChildRun, Row, median_run, run_child, usdface_command

SENTENCE = "The birch canoe slid on the smooth planks, and the boy was there when the sun rose over the hills."
# about 60 s of speech at espeak-ng's default rate
TEXT_60S = " ".join(LINES)
BATCH_ROWS = (60, 240)


def run(quick: bool) -> list[Row]:
    rows = [_speak_row("sentence", SENTENCE, 5)]
    if quick:
        return rows
    rows.append(_speak_row("60 s text", TEXT_60S, 3))
    small, large = (_batch_row(count) for count in BATCH_ROWS)
    rows += [small, large]
    extra_audio = large.metrics["audio_s"] - small.metrics["audio_s"]
    extra_wall = large.metrics["wall_s"] - small.metrics["wall_s"]
    rows.append(Row(
        "speak", f"batch, each further row ({BATCH_ROWS[1] - BATCH_ROWS[0]} rows more)",
        {"audio_s": extra_audio, "wall_s": extra_wall, "x_realtime": extra_audio / extra_wall, "ms_per_row": 1000 * extra_wall / (BATCH_ROWS[1] - BATCH_ROWS[0])},
        {}, "goal: >= 100x real time in a batch, where start-up is paid once",
    ))
    return rows


def _speak_row(name: str, text: str, repeat: int) -> Row:
    runs: list[tuple[ChildRun, float]] = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as out:
            shot = Path(out) / "shot"
            child = run_child([str(usdface_command()), "speak", text, "--out", str(shot)])
            runs.append((child, soundfile.info(str(shot / "dialogue.wav")).duration))
    median = median_run([child for child, _ in runs])
    seconds = runs[0][1]
    metrics = {"audio_s": seconds, "wall_s": median.wall_s, "x_realtime": seconds / median.wall_s,
               "cpu_s": median.cpu_s, "peak_MiB": median.peak_mib}
    return Row("speak", f"{name}: {len(text.split())} words, median of {repeat}", metrics, {}, "goal: >= 50x real time on 60 s")


def _batch_row(count: int) -> Row:
    with tempfile.TemporaryDirectory() as tmp:
        manifest = Path(tmp) / "manifest.csv"
        with manifest.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(["name", "text"])
            for index in range(count):
                writer.writerow([f"line{index:03d}", LINES[index % len(LINES)]])
        out = Path(tmp) / "out"
        child = run_child([str(usdface_command()), "batch", str(manifest), "--out", str(out), "--workers", "2"])
        seconds = sum(soundfile.info(str(wav)).duration for wav in out.glob("*/dialogue.wav"))
    metrics = {"audio_s": seconds, "wall_s": child.wall_s, "x_realtime": seconds / child.wall_s, "cpu_s": child.cpu_s}
    return Row("speak", f"batch of {count} text rows, 2 workers", metrics, {}, "goal: >= 100x real time in a batch")
