"""Speech front end speed: real-time factors of TTS (espeak-ng, flite), forced alignment and phone recognition on 5 s to 10 min of speech, and their memory peaks.

Each alignment and recognition runs in a fresh process, so its peak resident
memory is its own and the time includes loading the acoustic model and
decoders (the cost a one-shot command pays). "x" numbers are times faster than real time.
"""

from __future__ import annotations

import multiprocessing
import resource
import tempfile
import time
from pathlib import Path

import soundfile

from usdface.speech import synthesize

from .bench_speech_accuracy import HARVARD
from .harness import Row

SENTENCES = [s for group in HARVARD for s in group]
SECONDS_PER_SENTENCE = 2.15  # flite slt, with its pauses


def _text(seconds: float) -> str:
    count = max(1, round(seconds / SECONDS_PER_SENTENCE))
    return " ".join(SENTENCES[i % len(SENTENCES)] for i in range(count))


def _child(operation: str, wav: str, transcript: str, results) -> None:  # type: ignore[no-untyped-def]
    from usdface.speech import align, recognize

    start = time.perf_counter()
    track = align(wav, transcript) if operation == "align" else recognize(wav)
    elapsed = time.perf_counter() - start
    results.put((elapsed, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, track.source, len(track)))


def _in_fresh_process(operation: str, wav: Path, transcript: str) -> tuple[float, float, str]:
    context = multiprocessing.get_context("spawn")
    results = context.Queue()
    process = context.Process(target=_child, args=(operation, str(wav), transcript, results))
    process.start()
    elapsed, peak, source, _ = results.get(timeout=3600)
    process.join()
    return elapsed, peak, source


def run(quick: bool) -> list[Row]:
    targets = [5, 15] if quick else [5, 15, 40, 600]
    rows = []
    with tempfile.TemporaryDirectory(prefix="usdface-bench-") as scratch:
        for target in targets:
            text = _text(target)
            wav = Path(scratch) / f"clip{target}.wav"
            start = time.perf_counter()
            synthesize(text, wav, engine="flite")
            flite_s = time.perf_counter() - start
            start = time.perf_counter()
            espeak_track = synthesize(text, Path(scratch) / f"espeak{target}.wav")
            espeak_s = time.perf_counter() - start
            duration = soundfile.info(wav).duration
            align_s, align_mib, source = _in_fresh_process("align", wav, text)
            recognize_s, recognize_mib, _ = _in_fresh_process("recognize", wav, "")
            rows.append(Row(
                "speech_speed", f"{duration:.0f} s of flite slt speech ({len(text.split())} words)",
                metrics={
                    "tts_flite_x": duration / flite_s,
                    "tts_espeak_x": espeak_track.duration / espeak_s,
                    "align_x": duration / align_s,
                    "recognize_x": duration / recognize_s,
                    "align_peak_MiB": align_mib,
                    "recognize_peak_MiB": recognize_mib,
                },
                ratios={"align_s/recognize_s": align_s / recognize_s},
                note="" if source == "alignment" else f"alignment fell back to {source}",
            ))
    return rows
