"""`usdface batch` over a manifest of recorded lines vs running `usdface sync` once per line as a process.

Two sets of lines, both spoken by the project's TTS
(``usdface.speech.synthesize``, espeak-ng) and cached under
``benchmarks/.cache/batch/`` with their transcripts:

- ``short``: 24 short English sentences (one to two seconds each);
- ``5 s``: 24 lines of about five seconds, two of the sync benchmark's
  sentences each (``bench_sync.LINES``), spoken at three rates.

Every row is a ``sync`` row (recording + transcript -> shot) on the shared
built-in face, so both sides do the same work per line:

- ``per_process``: ``python -m usdface sync take.wav --transcript ... -o shot``
  once per line, one after the other (interpreter start, imports, acoustic
  model loading and the built-in face written into each shot, every time);
- ``batch_wN``: one ``python -m usdface batch manifest.csv -o out --workers N``
  process (workers keep the acoustic model loaded; the built-in face is written once).

``audio_per_wall`` is seconds of dialogue per second of wall time (higher is
faster; the goal for the 5 s lines is >= 50 on 2 cores); ``speedup`` is the
per-process wall time over the batch's (the median of 3 batches of each
worker count, taking turns), measured in the same run. ``quick=True`` uses
6 lines of each set instead of 24, and one batch of each.
"""

from __future__ import annotations

import csv
import hashlib
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .bench_sync import LINES
from .harness import HERE, Row

CACHE = HERE / ".cache" / "batch"
SENTENCES = (
    "Move the blue map.", "Hello there, Mike.", "We leave at dawn.", "Put it on the table.",
    "Nobody saw the fox.", "Turn left at the bridge.", "That is my coat.", "Bring two cups of tea.",
)
# two of the sync benchmark's sentences, spoken at these rates (words per minute), make a line of about 5 s
LONG_PAIRS = tuple(f"{a} {b}" for a, b in zip(LINES[0:16:2], LINES[1:16:2], strict=True))
LONG_RATES_WPM = (195, 210, 225)


def short_lines(count: int) -> list[tuple[Path, str, float]]:
    """(wav, transcript, seconds) of ``count`` cached short lines."""
    return [_line(SENTENCES[n % len(SENTENCES)], 150 + 15 * (n // len(SENTENCES))) for n in range(count)]


def five_second_lines(count: int) -> list[tuple[Path, str, float]]:
    """(wav, transcript, seconds) of ``count`` cached lines of about 5 s."""
    return [_line(LONG_PAIRS[n % len(LONG_PAIRS)], LONG_RATES_WPM[(n // len(LONG_PAIRS)) % len(LONG_RATES_WPM)]) for n in range(count)]


def _line(text: str, rate: int) -> tuple[Path, str, float]:
    import soundfile

    from usdface.speech import synthesize

    CACHE.mkdir(parents=True, exist_ok=True)
    key = hashlib.sha256(f"{text}|{rate}".encode()).hexdigest()[:12]
    wav = CACHE / f"line-{key}.wav"
    if not wav.is_file():
        synthesize(text, wav, rate=rate)
    return wav, text, float(soundfile.info(str(wav)).duration)


def write_manifest(path: Path, lines: list[tuple[Path, str, float]]) -> Path:
    """A batch manifest of sync rows, one per line."""
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["name", "audio", "transcript"])
        writer.writerows([f"l{n:03d}", str(wav), text] for n, (wav, text, _) in enumerate(lines))
    return path


def _usdface(*args: str) -> list[str]:
    return [sys.executable, "-m", "usdface", *args]


def _run(command: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    return time.perf_counter() - started


def run(quick: bool) -> list[Row]:
    count, repeat = (6, 1) if quick else (24, 3)
    rows = []
    for label, lines in (("", short_lines(count)), ("5 s lines, ", five_second_lines(count))):
        rows += _case(label, lines, repeat)
    return rows


def _case(label: str, lines: list[tuple[Path, str, float]], repeat: int) -> list[Row]:
    audio = sum(seconds for _, _, seconds in lines)
    work = Path(tempfile.mkdtemp(prefix="usdface-bench-batch-"))
    try:
        per_process = sum(_run(_usdface("sync", str(wav), "--transcript", text, "-o", str(work / "single" / f"l{n:03d}")))
                          for n, (wav, text, _) in enumerate(lines))
        manifest = write_manifest(work / "lines.csv", lines)
        rows = [
            Row("batch", f"{label}per_process x{len(lines)}", {"audio_s": audio, "wall_s": per_process, "audio_per_wall": audio / per_process},
                note="usdface sync once per line, sequentially"),
        ]
        walls: dict[int, list[float]] = {1: [], 2: []}
        for round_ in range(repeat):  # the two take turns, so a machine whose speed drifts slows both alike
            for workers, runs in walls.items():
                runs.append(_run(_usdface("batch", str(manifest), "-o", str(work / f"batch{workers}-{round_}"), "--workers", str(workers))))
        for workers, runs in walls.items():
            wall = statistics.median(runs)
            rows.append(Row(
                "batch", f"{label}batch_w{workers} x{len(lines)}, median of {repeat}",
                {"audio_s": audio, "wall_s": wall, "audio_per_wall": audio / wall},
                {"speedup": per_process / wall},
                note=f"one usdface batch process, {workers} worker(s), {os.cpu_count()} CPUs",
            ))
        return rows
    finally:
        shutil.rmtree(work, ignore_errors=True)
