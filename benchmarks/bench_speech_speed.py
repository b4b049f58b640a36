"""Speech front end speed: real-time factors of TTS (espeak-ng, flite), forced alignment and phone recognition on 5 s to 10 min of speech, and their memory peaks.

Each alignment and recognition runs in a fresh process, so its peak resident
memory is its own and the time includes loading the acoustic model and
decoders (the cost a one-shot command pays). "x" numbers are times faster than real time.
The in-process feature front end (``usdface.speech.features``: pocketsphinx's
cepstra, then the model's features) is timed on a minute of audio, and the
resident memory it leaves behind over 2,000 calls is measured (a front end
leaked per call would add about 100 MB).
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile

from usdface.speech import synthesize
from usdface.speech.calibrate import harvard_lists

from .harness import Row, best_time

SENTENCES = [s for group in harvard_lists().values() for s in group]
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


def _resident_bytes() -> int:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _features(quick: bool) -> list[Row]:
    """The feature front end on a minute of noise: best of 3 times, and resident growth over 2,000 short calls."""
    from usdface.speech.features import cepstra, model_features

    samples = (np.random.default_rng(3).standard_normal(60 * 16_000) * 3_000).astype(np.int16)
    cepstra(samples[:16_000])
    cep = cepstra(samples)
    metrics = {
        "frames": float(cep.shape[0]),
        "cepstra_ms": best_time(lambda: cepstra(samples), repeat=3) * 1000.0,
        "model_features_ms": best_time(lambda: model_features(cep), repeat=3) * 1000.0,
    }
    if Path("/proc/self/statm").is_file():
        short = (np.random.default_rng(2).standard_normal(4_800) * 3_000).astype(np.int16)
        for _ in range(100):
            cepstra(short)
        before = _resident_bytes()
        calls = 200 if quick else 2_000
        for _ in range(calls):
            cepstra(short)
        metrics[f"resident_growth_MB_over_{calls}_calls"] = (_resident_bytes() - before) / 1e6
    return [Row(
        "speech_speed", "feature front end, 60 s of noise (in process)", metrics=metrics,
        note="about 27 ms and 1 ms on one core of the development machine; a leaked front end per call would add ~100 MB over 2,000 calls",
    )]


def run(quick: bool) -> list[Row]:
    targets = [5, 15] if quick else [5, 15, 40, 600]
    rows = _features(quick)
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
