"""`usdface sync` (audio + transcript -> shot) vs Rhubarb Lip Sync's pocketSphinx recogniser with a dialog file, on 5 s / 60 s / 10 min clips.

The clips are English lines spoken by the project's own TTS
(``usdface.speech.synthesize``, espeak-ng) at a few speaking rates, joined
with short pauses and padded with silence to the exact length; they are
cached under ``benchmarks/.cache/sync/`` (keyed by what makes them) with
their transcripts.

Both sides run as whole processes on the same clip in the same run, taking
turns (ours, Rhubarb, ours, ...) so that a machine whose speed drifts slows
both alike, and the median run of each is kept:

- ours: the ``usdface sync CLIP --transcript TEXT --out SHOT`` command of
  this interpreter's environment (else of the project's ``.venv``), start-up
  and imports included.
- Rhubarb: ``rhubarb -r pocketSphinx --dialogFile transcript.txt clip.wav``.
  The binary is the one named by the ``RHUBARB`` environment variable, else
  ``rhubarb`` on ``PATH``; without either, only our numbers are reported.
  Rhubarb is not part of this project: build it yourself (it needs its
  ``res/`` folder beside the binary). The note records its version, and
  says so when ``res/sphinx/acoustic-model`` holds a PTM model rather than
  the continuous cmusphinx-en-us-5.2 model of Rhubarb's releases.

``*_x_realtime`` is audio seconds / process wall seconds (higher is
faster); ``rhubarb/ours`` is Rhubarb's process wall time over ours (the goal
is >= 10). ``*_cpu_s`` is the child's user + system CPU time (Rhubarb
decodes on several threads, ours scores on two), peak memory its maximum resident
set, both from ``os.wait4``.
``quick=True`` runs only the 5 s clip.

The last row is a batch of 5 s lines (the batch benchmark's 24 lines of
about 5 s with their transcripts, ``bench_batch.five_second_lines``): ours
is one ``usdface batch MANIFEST --out OUT --workers 2`` process (start-up
paid once; the goal is >= 50x real time on 2 cores), Rhubarb's is the sum
over the lines of one Rhubarb process per line, which is how Rhubarb runs
a batch.
"""

from __future__ import annotations

import hashlib
import itertools
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .harness import HERE, ChildRun, Row, median_run, run_child, usdface_command

CACHE = HERE / ".cache" / "sync"
REPO = HERE.parent
PAUSE_S = 0.35
RATES_WPM = (165, 180, 150, 195)

LINES = (
    "The quick brown fox jumps over the lazy dog.",
    "She sells sea shells by the sea shore every summer morning.",
    "Please bring the big blue box of paper to my office.",
    "We were thinking about visiting our friends in the north.",
    "How much wood would a woodchuck chuck if it could chuck wood?",
    "Television pictures arrived from the moon in nineteen sixty nine.",
    "A judge gave the young jury a very short choice.",
    "Thank you for waiting, the doctor will see you shortly.",
    "My father always said that patience is a virtue.",
    "Fresh vegetables and warm bread were waiting on the table.",
    "Which way is the train station from here, please?",
    "Seven gray geese flew over the frozen lake at dawn.",
    "I measured the treasure twice before we shared it.",
    "Our new yellow umbrella kept us dry through the storm.",
    "Could you help me choose a gift for my mother?",
    "The children laughed and played until the sun went down.",
    "Good morning, everyone.",
    "Yes, of course.",
)

# (case name, audio seconds, timed repeats: the best is kept)
CLIPS = (("5 s", 5.0, 5), ("60 s", 60.0, 3), ("10 min", 600.0, 1))

@dataclass(frozen=True)
class Clip:
    """A cached test clip: the WAV, its transcript file and its length."""

    wav: Path
    transcript: Path
    seconds: float


def run(quick: bool) -> list[Row]:
    rhubarb = _find_rhubarb()
    note = _rhubarb_note(rhubarb)
    rows = []
    for name, seconds, repeat in CLIPS[:1] if quick else CLIPS:
        clip = make_clip(seconds)
        # the two tools take turns, so a machine whose speed drifts (a shared host) slows both alike
        ours_runs, their_runs = [], []
        for _ in range(repeat):
            ours_runs.append(_run_ours(clip))
            if rhubarb is not None:
                their_runs.append(_run_rhubarb(rhubarb, clip))
        ours = median_run(ours_runs)
        metrics = {
            "audio_s": clip.seconds,
            "ours_s": ours.wall_s,
            "ours_x_realtime": clip.seconds / ours.wall_s,
            "ours_cpu_s": ours.cpu_s,
            "ours_peak_MiB": ours.peak_mib,
        }
        ratios = {}
        if rhubarb is not None:
            theirs = median_run(their_runs)
            metrics |= {
                "rhubarb_s": theirs.wall_s,
                "rhubarb_x_realtime": clip.seconds / theirs.wall_s,
                "rhubarb_cpu_s": theirs.cpu_s,
                "rhubarb_peak_MiB": theirs.peak_mib,
            }
            ratios["rhubarb/ours"] = theirs.wall_s / ours.wall_s
        rows.append(Row("sync", f"{name} clip (espeak-ng speech, with transcript), median of {repeat}", metrics, ratios, note))
    if not quick:
        rows.append(_batch_row(rhubarb, note))
    return rows


def _batch_row(rhubarb: Path | None, note: str, lines: int = 24, repeat: int = 3, workers: int = 2) -> Row:
    """``usdface batch`` of ``lines`` 5 s lines against Rhubarb once per line, taking turns."""
    from .bench_batch import five_second_lines

    takes = [Clip(wav, _transcript_file(wav, text), seconds) for wav, text, seconds in five_second_lines(lines)]
    audio = sum(take.seconds for take in takes)
    ours_runs, their_runs = [], []
    for _ in range(repeat):
        ours_runs.append(_run_batch(takes, workers))
        if rhubarb is not None:
            runs = [_run_rhubarb(rhubarb, take) for take in takes]
            their_runs.append(ChildRun(sum(r.wall_s for r in runs), sum(r.cpu_s for r in runs), max(r.peak_mib for r in runs), ""))
    ours = median_run(ours_runs)
    metrics = {"audio_s": audio, "ours_s": ours.wall_s, "ours_x_realtime": audio / ours.wall_s, "ours_cpu_s": ours.cpu_s,
               "ours_peak_MiB": ours.peak_mib}
    ratios = {}
    if rhubarb is not None:
        theirs = median_run(their_runs)
        metrics |= {"rhubarb_s": theirs.wall_s, "rhubarb_x_realtime": audio / theirs.wall_s, "rhubarb_cpu_s": theirs.cpu_s,
                    "rhubarb_peak_MiB": theirs.peak_mib}
        ratios["rhubarb/ours"] = theirs.wall_s / ours.wall_s
    case = f"batch of {len(takes)} 5 s lines (espeak-ng speech, with transcripts), median of {repeat}"
    return Row("sync", case, metrics, ratios, f"ours: one usdface batch process, {workers} workers, goal >= 50x real time; "
               f"Rhubarb: one process per line; {note.removeprefix('goal: rhubarb/ours >= 10; ')}")


def _transcript_file(wav: Path, text: str) -> Path:
    """A line's transcript beside its recording, for Rhubarb's dialog file."""
    from usdface.fileio import atomic_write_text

    path = wav.with_suffix(".txt")
    if not path.is_file() or path.read_text() != text + "\n":
        atomic_write_text(path, text + "\n")
    return path


def _run_batch(takes: list[Clip], workers: int) -> ChildRun:
    """One ``usdface batch`` process over a manifest of ``takes``."""
    from .bench_batch import write_manifest

    with tempfile.TemporaryDirectory() as out:
        manifest = write_manifest(Path(out) / "lines.csv", [(t.wav, t.transcript.read_text().strip(), t.seconds) for t in takes])
        child = run_child([str(usdface_command()), "batch", str(manifest), "--out", str(Path(out) / "shots"), "--workers", str(workers)])
        if len(list(Path(out, "shots").glob("*/shot.usda"))) != len(takes):
            raise RuntimeError("usdface batch did not write every line's shot")
    return child


def make_clip(seconds: float) -> Clip:
    """The cached clip of exactly ``seconds``: TTS lines and pauses, padded with silence."""
    key = hashlib.sha256(repr((seconds, PAUSE_S, RATES_WPM, LINES)).encode()).hexdigest()[:12]
    wav = CACHE / f"clip-{seconds:g}s-{key}.wav"
    transcript = wav.with_suffix(".txt")
    if not (wav.is_file() and transcript.is_file()):
        _synthesise_clip(seconds, wav, transcript)
    return Clip(wav, transcript, seconds)


def _synthesise_clip(seconds: float, wav: Path, transcript: Path) -> None:
    import soundfile

    from usdface.fileio import atomic_path, atomic_write_text
    from usdface.speech import synthesize

    pieces: list[np.ndarray] = []
    said: list[str] = []
    rate = 0
    length = 0
    misses = 0  # lines in a row that did not fit into what is left
    with tempfile.TemporaryDirectory() as tmp:
        for index in itertools.count():
            if misses == len(LINES):
                break
            text = LINES[index % len(LINES)]
            spoken = Path(tmp) / f"line{index}.wav"
            synthesize(text, out_wav=spoken, rate=RATES_WPM[index % len(RATES_WPM)])
            samples, rate = soundfile.read(spoken, dtype="float32", always_2d=True)
            line = samples[:, 0]
            pause = np.zeros(int(PAUSE_S * rate), dtype=np.float32)
            if (length + line.size + pause.size) / rate > seconds:
                misses += 1
                continue
            misses = 0
            pieces += [line, pause]
            said.append(text)
            length += line.size + pause.size
    if not said:
        raise ValueError(f"no line fits into {seconds} s")
    audio = np.concatenate([*pieces, np.zeros(round(seconds * rate) - length, dtype=np.float32)])
    with atomic_path(wav) as tmp_wav:
        soundfile.write(tmp_wav, audio, rate, subtype="PCM_16")
    atomic_write_text(transcript, " ".join(said) + "\n")


def _run_ours(clip: Clip) -> ChildRun:
    """``usdface sync CLIP --transcript TEXT --out SHOT`` as a whole process."""
    with tempfile.TemporaryDirectory() as out:
        shot = Path(out) / "shot"
        child = run_child([str(usdface_command()), "sync", str(clip.wav), "--out", str(shot), "--transcript", str(clip.transcript)])
        if not (shot / "shot.usda").is_file():
            raise RuntimeError(f"usdface sync wrote no shot.usda for {clip.wav}")
    return child


def _run_rhubarb(rhubarb: Path, clip: Clip) -> ChildRun:
    with tempfile.TemporaryDirectory() as out:
        cues = Path(out) / "cues.tsv"
        command = [str(rhubarb), "-q", "-r", "pocketSphinx", "--dialogFile", str(clip.transcript), "-o", str(cues), str(clip.wav)]
        child = run_child(command)
        if not cues.is_file() or not cues.read_text().strip():
            raise RuntimeError(f"rhubarb wrote no mouth cues for {clip.wav}")
    return child


def _find_rhubarb() -> Path | None:
    named = os.environ.get("RHUBARB") or shutil.which("rhubarb")
    return Path(named) if named else None


def _rhubarb_note(rhubarb: Path | None) -> str:
    if rhubarb is None:
        return "goal: rhubarb/ours >= 10; Rhubarb not found (set RHUBARB or put rhubarb on PATH), ours only"
    version = subprocess.run([str(rhubarb), "--version"], check=True, capture_output=True, text=True, timeout=60).stdout.strip()
    params = rhubarb.resolve().parent / "res" / "sphinx" / "acoustic-model" / "feat.params"
    name = version.replace("Rhubarb Lip Sync version", "Rhubarb")
    if params.is_file() and "-model ptm" in params.read_text():
        return f"goal: rhubarb/ours >= 10; {name} with the ptm acoustic model (faster than the cont model its releases ship)"
    return f"goal: rhubarb/ours >= 10; {name}"
