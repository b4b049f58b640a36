"""Lip sync in other languages: recorded-speech alignment with a transcript, and without one, per held-out language.

Test speech is espeak-ng only (no recordings, no other synthesizer), and never
what the aligner renders: each sentence of ``benchmarks/languages.toml`` is
spoken by another voice variant (+m3, +f2, +klatt, +m7, +f4, +m1, +f3,
+klatt4 in turn), at a seeded random rate (140-220 words a minute) and pitch
(25-75), with pauses of 80-300 ms after a quarter of the words (SSML breaks),
then resampled to 16 kHz, played in a seeded synthetic room (an exponentially
decaying noise impulse response, RT60 0.15-0.4 s, direct-to-reverberant ratio
3-12 dB) and mixed with low-tilted noise at 20-35 dB SNR. The reference is
that test rendering's own IPA phoneme events, clean, with each voiceless
stop starting at its closure (the near-silence before espeak-ng's release
event; :func:`usdface.speech.rendering.closure_starts`, as the aligner
treats its own rendering).

Scores, per language, at the Madsen-4 level (``viseme_set("madsen4").viseme_of``):
closed recall (10 ms frames where the reference is ``closed`` and the track
is too), lip-closure onsets (a reference phone that starts a closed run,
matched by name) within 20 ms, balanced accuracy over the five classes
(closed, oval, FV, other and sil, 10 ms frames; a frame outside every phone,
before the first one included, is ``sil``), and the share of matched phone
starts within 20 and 50 ms. Columns (see ``METHODS``): ``english`` (forced
alignment on the English acoustic model,
:func:`usdface.speech.align_language.english_model_segments`),
``english_refined`` (then the English-fitted acoustic refinement of
:mod:`usdface.speech.refine`), ``english_releases`` (then
:func:`usdface.speech.lip_closures.stop_releases`), ``rounded`` (then one
end shift for every bilabial closure before a rounded phone, the median end
error of the other languages: the previous shipped path), ``contexts``
(``english_releases``, then
:func:`usdface.speech.lip_closures.bilabial_releases` with a shift per
closure class and context, each the median end error of the other
languages), ``murmur`` (``english_releases``, then
:func:`usdface.speech.lip_closures.murmur_releases` at the window chosen
for ``shipped``), ``shipped`` (``murmur``, then ``bilabial_releases``; the
window is the one of ``MURMUR_WINDOWS`` with the best mean closed F1 on the
other languages, with the shifts fitted after it there, and the shifts are
fitted on the other languages: leave one language out; the shipped
``MURMUR_WINDOW_S`` and ``BILABIAL_RELEASE_S`` (usdface/speech/data/lip_closures.toml)
are the fit on all of them, the mean row's ``murmur_window_ms`` and ``release_ms_*``), ``warp`` (DTW onto espeak-ng's rendering),
``warp_refined`` and ``warp_releases`` (the same steps after the warp),
``shipped_offset`` (shipped, then a start offset per articulation class
fitted on the other languages), and without a transcript (classes only):
``asr_allphone`` (pocketsphinx's allphone search, the previous path),
``asr_loop`` (:func:`usdface.speech.align_language.recognize_in`'s loop of
context-independent English phones, no bias, no delay) and ``asr`` (the
shipped loop; its class biases, its extra bias for M and its delay chosen
from ``RECOGNITION_GRID`` by coordinate ascent on the mean closed F1 of
the other languages: leave one language out; the shipped
``RECOGNITION_BIAS`` and ``RECOGNITION_DELAY_S`` (usdface/speech/data/phone_classes.toml) are the fit on all of them,
the mean row's ``recognition_*``). The speed row times ``usdface sync --language fr`` on a 60 s passage
as a whole process (median of 3).
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
import tomllib
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from usdface import ipa
from usdface.errors import PhonemeError
from usdface.speech import espeak
from usdface.speech.align_language import align_in, recognize_in
from usdface.speech.audio import from_samples
from usdface.speech.lip_closures import (
    BILABIAL_RELEASE_S,
    MURMUR_WINDOW_S,
    bilabial,
    bilabial_releases,
    murmur_releases,
    release_class,
    release_context,
    rounded,
)
from usdface.speech.matching import matched_pairs
from usdface.speech.phone_classes import RECOGNITION_BIAS, RECOGNITION_DELAY_S, phone_loop_pieces, phone_loop_segments
from usdface.speech.rendering import closure_starts
from usdface.track import SILENCE, PhonemeSegment
from usdface.visemes import viseme_set

from .harness import Row, median_run, run_child, usdface_command

DATA = Path(__file__).resolve().parent / "languages.toml"
CACHE = Path(__file__).resolve().parent / ".cache" / "languages"
VARIANTS = ("m3", "f2", "klatt", "m7", "f4", "m1", "f3", "klatt4")
SAMPLE_RATE = 16000
FPS = 100
CLASSES = ("closed", "oval", "FV", "other", "sil")
MADSEN = viseme_set("madsen4")
QUICK_LANGUAGES = ("fr", "ru", "hi")
SPEED_LANGUAGE = "fr"
SPEED_SECONDS = 60.0


@dataclass(frozen=True)
class Take:
    """One test sentence: degraded 16 kHz samples and the clean rendering's reference phones."""

    language: str
    text: str
    samples: np.ndarray
    truth: tuple[PhonemeSegment, ...]


def sentences() -> dict[str, list[str]]:
    with DATA.open("rb") as handle:
        return {code: list(entry["sentences"]) for code, entry in tomllib.load(handle).items()}


def _resampled(samples: np.ndarray, rate: int) -> np.ndarray:
    from scipy.signal import resample_poly

    common = math.gcd(rate, SAMPLE_RATE)
    return resample_poly(samples, SAMPLE_RATE // common, rate // common).astype(np.float32)


def reference_segments(raw: espeak.RawSynthesis, samples: np.ndarray) -> list[PhonemeSegment]:
    """The phones of a synthesis named in IPA, each to the next event (a language switch or lone modifier joins the one before)."""
    events = [e for e in raw.events if e.kind == "phoneme"]
    segments: list[PhonemeSegment] = []
    for index, event in enumerate(events):
        start = event.sample / raw.sample_rate
        end = (events[index + 1].sample if index + 1 < len(events) else raw.pcm.size) / raw.sample_rate
        name = ipa.normalise(event.value) if event.value else SILENCE
        if name != SILENCE and not name.startswith("("):
            try:
                ipa.features(name)
            except PhonemeError:
                name = ""
        if not name or name.startswith("("):
            if segments:
                segments[-1] = replace(segments[-1], end=end)
            continue
        if end <= start:
            continue
        if segments and name == SILENCE and segments[-1].is_silence:
            segments[-1] = replace(segments[-1], end=end)
            continue
        segments.append(PhonemeSegment(name, start, end))
    return closure_starts(segments, samples, SAMPLE_RATE)


def degrade(samples: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A room and a microphone (see the module docstring)."""
    from scipy.signal import fftconvolve

    rt60, drr, snr = rng.uniform(0.15, 0.4), rng.uniform(3.0, 12.0), rng.uniform(20.0, 35.0)
    length = int(rt60 * SAMPLE_RATE)
    tail = rng.standard_normal(length) * np.exp(-6.9 * np.arange(length) / SAMPLE_RATE / rt60)
    tail[: int(0.003 * SAMPLE_RATE)] = 0.0
    tail *= math.sqrt(10 ** (-drr / 10) / float(np.sum(tail ** 2)))
    tail[0] = 1.0
    wet = fftconvolve(samples, tail)[: samples.size]
    wet *= 0.5 / (float(np.max(np.abs(wet))) + 1e-9)
    white = rng.standard_normal(wet.size + 1)
    noise = white[1:] + 0.9 * white[:-1]
    noise *= math.sqrt(float(np.mean(wet ** 2)) / 10 ** (snr / 10) / float(np.mean(noise ** 2)))
    return (wet + noise).astype(np.float32)


def test_speech(language: str, index: int, text: str, gap_share: float = 0.25) -> tuple[np.ndarray, list[PhonemeSegment]]:
    """The degraded test speech of one sentence and its reference (seeded by language, index and text)."""
    seed = int(hashlib.sha1(f"{language}|{index}|{text}".encode()).hexdigest()[:8], 16)
    rng = np.random.default_rng(seed)
    words = text.split()
    parts = []
    for number, word in enumerate(words):
        parts.append(word.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;"))
        if number + 1 < len(words) and rng.random() < gap_share:
            parts.append(f'<break time="{int(rng.integers(80, 300))}ms"/>')
    voice = f"{language}+{VARIANTS[index % len(VARIANTS)]}"
    rate, pitch = int(rng.integers(140, 220)), int(rng.integers(25, 75))
    raw = espeak.raw_synthesis("<speak>" + " ".join(parts) + "</speak>", voice, ssml=True, ipa=True, rate=rate, pitch=pitch)
    clean = _resampled(raw.pcm.astype(np.float32) / 32768.0, raw.sample_rate)
    return degrade(clean, rng), reference_segments(raw, clean)


def take(language: str, index: int, text: str) -> Take:
    """A test take, from the cache when there."""
    key = hashlib.sha1(f"{language}|{index}|{text}|{espeak.EspeakEngine().version}|1".encode()).hexdigest()[:16]
    path = CACHE / f"{language}-{key}.npz"
    if path.is_file():
        data = np.load(path, allow_pickle=False)
        stored = tuple(PhonemeSegment(p, float(s), float(e)) for p, s, e in json.loads(str(data["truth"])))
        return Take(language, text, data["samples"], stored)
    samples, truth = test_speech(language, index, text)
    CACHE.mkdir(parents=True, exist_ok=True)
    np.savez(path, samples=samples, truth=json.dumps([(s.phoneme, s.start, s.end) for s in truth]))
    return Take(language, text, samples, tuple(truth))


def _labels(segments, duration: float) -> list[str]:
    times = (np.arange(int(duration * FPS)) + 0.5) / FPS
    starts = np.array([s.start for s in segments])
    index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(segments) - 1)
    return [MADSEN.viseme_of(segments[i].phoneme) if segments[i].start <= t < segments[i].end else "sil" for t, i in zip(times, index)]


def scores(pairs: list[tuple[Take, list[PhonemeSegment]]], starts: bool = True) -> dict[str, float]:
    """Closed recall, onsets within 20 ms, balanced accuracy and starts within 20 / 50 ms over the takes."""
    confusion: dict[tuple[str, str], int] = defaultdict(int)
    errors: list[float] = []
    onsets: list[float] = []
    for item, ours in pairs:
        duration = item.samples.size / SAMPLE_RATE
        for truth_label, our_label in zip(_labels(item.truth, duration), _labels(ours, duration)):
            confusion[truth_label, our_label] += 1
        if not starts:
            continue
        truth = item.truth
        for i, j in matched_pairs([s.phoneme for s in truth], [s.phoneme for s in ours]):
            if truth[i].is_silence:
                continue
            error = abs(ours[j].start - truth[i].start)
            errors.append(error)
            closed = MADSEN.viseme_of(truth[i].phoneme) == "closed"
            if closed and (i == 0 or MADSEN.viseme_of(truth[i - 1].phoneme) != "closed"):
                onsets.append(error)
    recall = {c: confusion[c, c] / max(sum(confusion[c, d] for d in CLASSES), 1) for c in CLASSES}
    present = [c for c in CLASSES if sum(confusion[c, d] for d in CLASSES)]
    result = {"closed_recall_pct": 100 * recall["closed"], "balanced_accuracy_pct": 100 * float(np.mean([recall[c] for c in present]))}
    predicted_closed = sum(confusion[d, "closed"] for d in CLASSES)
    result["closed_precision_pct"] = 100 * confusion["closed", "closed"] / max(predicted_closed, 1)
    if starts:
        within = np.array(errors), np.array(onsets)
        result.update({"onsets_within20_pct": float((within[1] < 0.02).mean() * 100) if onsets else math.nan,
                       "starts_within20_pct": float((within[0] < 0.02).mean() * 100),
                       "starts_within50_pct": float((within[0] < 0.05).mean() * 100),
                       "onsets": float(len(onsets)), "starts": float(len(errors))})
    return result


def start_errors(pairs: list[tuple[Take, list[PhonemeSegment]]]) -> dict[str, list[float]]:
    """Signed start errors (ours - truth) per articulation class of the matched phones."""
    found: dict[str, list[float]] = defaultdict(list)
    for item, ours in pairs:
        for i, j in matched_pairs([s.phoneme for s in item.truth], [s.phoneme for s in ours]):
            if not item.truth[i].is_silence and j > 0:
                found[ipa.articulation_class(ours[j].phoneme)].append(ours[j].start - item.truth[i].start)
    return found


def with_offsets(segments: list[PhonemeSegment], offsets: dict[str, float]) -> list[PhonemeSegment]:
    """Each start after a contiguous phone moved by its class's offset, kept inside its neighbours."""
    result = list(segments)
    for index in range(1, len(result)):
        segment, before = result[index], result[index - 1]
        if segment.is_silence or abs(before.end - segment.start) > 1e-9:
            continue
        start = segment.start - offsets.get(ipa.articulation_class(segment.phoneme), 0.0)
        start = min(max(start, before.start + 0.005), segment.end - 0.005)
        if start <= before.start or start >= segment.end:
            continue
        result[index] = replace(segment, start=start)
        result[index - 1] = replace(before, end=start)
    return result


def _metrics(prefix: str, values: dict[str, float]) -> dict[str, float]:
    return {f"{prefix}_{k}": v for k, v in values.items() if k not in ("onsets", "starts")}


def speed_row() -> Row:
    """``usdface sync --language fr`` on a 60 s passage, as a whole process (median of 3)."""
    texts = sentences()[SPEED_LANGUAGE]
    chunks, truth_text, total = [], [], 0.0
    index = 0
    while total < SPEED_SECONDS:
        text = texts[index % len(texts)]
        samples, _ = test_speech(SPEED_LANGUAGE, index, text, gap_share=0.1)
        chunks.append(samples)
        truth_text.append(text)
        total += samples.size / SAMPLE_RATE
        index += 1
    passage = np.concatenate(chunks)[: int(SPEED_SECONDS * SAMPLE_RATE)]
    import soundfile

    with tempfile.TemporaryDirectory(prefix="usdface-bench-") as scratch:
        folder = Path(scratch)
        wav, transcript = folder / "passage.wav", folder / "passage.txt"
        soundfile.write(wav, passage, SAMPLE_RATE, subtype="PCM_16")
        transcript.write_text(" ".join(truth_text), encoding="utf-8")
        command = [str(usdface_command()), "sync", str(wav), "--transcript", str(transcript), "--language", SPEED_LANGUAGE,
                   "-o", str(folder / "shot")]
        runs = [run_child(command) for _ in range(3)]
    run = median_run(runs)
    return Row("languages", f"usdface sync --language {SPEED_LANGUAGE}, {SPEED_SECONDS:.0f} s passage (whole process)",
               metrics={"audio_s": SPEED_SECONDS, "wall_s": run.wall_s, "cpu_s": run.cpu_s, "peak_MiB": run.peak_mib,
                        "x_real_time": SPEED_SECONDS / run.wall_s},
               note="goal >= 20x real time on 2 cores; the transcript is the passage's sentences (its last one cut short)")


METHODS = {  # column: (method, refine, releases); murmur_releases and bilabial_releases come after, fitted leave one language out
    "english": ("english_model", False, False),
    "english_refined": ("english_model", True, False),
    "english_releases": ("english_model", True, True),
    "warp": ("warp", False, False),
    "warp_refined": ("warp", True, False),
    "warp_releases": ("warp", True, True),
}
MURMUR_WINDOWS = (0.0, 0.01, 0.02, 0.03, 0.04)  # the murmur_releases windows a fit chooses from (s)
MIN_FIT = 10  # a (class, context) pair of BILABIAL_RELEASE_S is fitted on at least this many closures, else 0
NOTE = ("english = forced alignment on the English acoustic model (IPA phones as English phones); english_refined = + the "
        "English-fitted refinement; english_releases = + stop releases after pauses; rounded = + closures before rounded "
        "phones ending later (one median, the previous shipped path); contexts = english_releases + a bilabial end shift "
        "per closure class and context; murmur = english_releases + a nasal's end at its murmur's opening; shipped = "
        "murmur + the shifts per class and context (window and shifts fitted on the other languages); warp = DTW onto "
        "espeak-ng's rendering; warp_refined = warp + refinement; warp_releases = + stop releases; shipped_offset = "
        "shipped + per-class start offsets fitted on the other languages; no transcript: asr_allphone = pocketsphinx "
        "allphone (the previous path), asr_loop = loop of context-independent English phones, asr = the loop with "
        "class biases and a delay fitted on the other languages; "
        "goals: closed recall >= 90, onsets within 20 ms >= 85, BA >= 80, starts within 50 ms >= 95 (%)")
Pairs = list[tuple[Take, list[PhonemeSegment]]]
# The values recognize_in's biases (by Madsen-4 class, and for the phone M on
# top of its class's) and its delay (ms) are chosen from; the first of each is
# where the ascent starts.
RECOGNITION_GRID: dict[str, tuple[float, ...]] = {
    "closed": tuple(float(v) for v in range(0, 13)), "oval": tuple(float(v) for v in range(0, 13)),
    "FV": tuple(float(v) for v in range(0, 13)), "sil": (0.0, -1.0, -2.0, -3.0, -4.0, 1.0, 2.0),
    "M": (0.0, -1.0, -2.0, -3.0, -4.0, -5.0, -6.0, 1.0, 2.0), "delay_ms": (0.0, 5.0, 10.0, 15.0),
}
Recognition = tuple[tuple[str, float], ...]


def release_key(phone: str, after: str) -> tuple[str, str] | None:
    """The key of BILABIAL_RELEASE_S for a closure ``phone`` running into ``after`` (None: not a nasal or stop)."""
    kind = release_class(phone)
    return (kind, release_context(after)) if kind else None


def release_errors(pairs: Pairs, key: Callable[[str, str], tuple[str, str] | None] = release_key) -> dict[tuple[str, str], list[float]]:
    """Signed end errors (ours - truth) of the matched bilabial closures that touch the next phone, per ``key``."""
    found: dict[tuple[str, str], list[float]] = defaultdict(list)
    for item, ours in pairs:
        for i, j in matched_pairs([s.phoneme for s in item.truth], [s.phoneme for s in ours]):
            if j + 1 < len(ours) and abs(ours[j].end - ours[j + 1].start) <= 1e-9 and bilabial(ours[j].phoneme):
                name = key(ours[j].phoneme, ours[j + 1].phoneme)
                if name is not None:
                    found[name].append(ours[j].end - item.truth[i].end)
    return found


def fitted_shifts(pairs: Pairs) -> dict[tuple[str, str], float]:
    """BILABIAL_RELEASE_S fitted on ``pairs``: minus the median end error of each pair with at least MIN_FIT closures."""
    return {name: -float(np.median(errors)) for name, errors in sorted(release_errors(pairs).items()) if len(errors) >= MIN_FIT}


def rounded_shifts(pairs: Pairs) -> dict[tuple[str, str], float]:
    """The previous shipped fit: one median end error of every bilabial closure before a rounded phone."""
    errors = release_errors(pairs, key=lambda phone, after: ("any", "rounded") if rounded(after) else None)[("any", "rounded")]
    return {(kind, "rounded"): -float(np.median(errors)) for kind in ("nasal", "voiced", "voiceless")}


def closed_f1(pairs_by_language: list[Pairs]) -> float:
    """The mean over languages of the closed class's F1 (frames; recall and precision as in :func:`scores`)."""
    values = []
    for pairs in pairs_by_language:
        found = scores(pairs, starts=False)
        recall, precision = found["closed_recall_pct"], found["closed_precision_pct"]
        values.append(2 * recall * precision / max(recall + precision, 1e-9))
    return float(np.mean(values))


def fitted_release(takes: dict[str, list[Take]], murmured: dict[float, dict[str, list[list[PhonemeSegment]]]],
                   languages: list[str]) -> tuple[float, dict[tuple[str, str], float]]:
    """The murmur window (of MURMUR_WINDOWS, best closed F1 with the shifts fitted after it) and the shifts, on ``languages``."""
    best: tuple[float, float, dict[tuple[str, str], float]] | None = None
    for window in MURMUR_WINDOWS:
        shifts = fitted_shifts([(t, w) for language in languages for t, w in zip(takes[language], murmured[window][language])])
        f1 = closed_f1([list(zip(takes[language], [bilabial_releases(w, shifts) for w in murmured[window][language]]))
                        for language in languages])
        if best is None or f1 > best[0] + 1e-9:
            best = (f1, window, shifts)
    assert best is not None
    return best[1], best[2]


def _recognised(pieces: list[list[tuple[int, np.ndarray]]], setting: Recognition) -> list[list[PhonemeSegment]]:
    values = dict(setting)
    bias = {k: v for k, v in values.items() if k != "delay_ms" and v}
    return [phone_loop_segments(p, bias, values["delay_ms"] / 1000) for p in pieces]


def closed_f1_of(found: dict[str, float]) -> float:
    """The closed class's F1 of :func:`scores`' recall and precision (%)."""
    recall, precision = found["closed_recall_pct"], found["closed_precision_pct"]
    return 2 * recall * precision / max(recall + precision, 1e-9)


def recognition_objective(found: dict[str, float]) -> float:
    """What fitted_recognition maximises, the mean over languages of this: the closed F1."""
    return closed_f1_of(found)


def fitted_recognition(takes: dict[str, list[Take]], pieces: dict[str, list[list[tuple[int, np.ndarray]]]],
                       languages: list[str], memo: dict[tuple[Recognition, str], dict[str, float]]) -> Recognition:
    """recognize_in's biases and delay on ``languages``: coordinate ascent over RECOGNITION_GRID on the mean recognition_objective (ties: the earlier value)."""

    def objective(setting: Recognition) -> float:
        values = []
        for language in languages:
            if (setting, language) not in memo:
                memo[setting, language] = scores(list(zip(takes[language], _recognised(pieces[language], setting))), starts=False)
            values.append(recognition_objective(memo[setting, language]))
        return float(np.mean(values))

    current = {name: grid[0] for name, grid in RECOGNITION_GRID.items()}
    best = objective(tuple(current.items()))
    for _ in range(10):
        moved = False
        for name, grid in RECOGNITION_GRID.items():
            for value in grid:
                trial = tuple({**current, name: value}.items())
                found = objective(trial)
                if found > best + 1e-9:
                    best, current, moved = found, dict(trial), True
        if not moved:
            break
    return tuple(current.items())


def _key_name(name: tuple[str, str]) -> str:
    return f"release_ms_{name[0]}_{name[1]}"


def run(quick: bool) -> list[Row]:
    table = sentences()
    languages = [code for code in table if code in QUICK_LANGUAGES] if quick else list(table)
    results: dict[str, dict[str, list]] = {}
    for language in languages:
        takes = [take(language, index, text) for index, text in enumerate(table[language][: 3 if quick else None])]
        audio = [from_samples(t.samples, SAMPLE_RATE) for t in takes]
        entry: dict[str, list] = {"takes": takes}
        for column, (method, refine, releases) in METHODS.items():
            entry[column] = [list(align_in(a, t.text, language, method=method, refine=refine, releases=releases,
                                           murmur_window_s=0.0, release_shifts={}).segments) for a, t in zip(audio, takes)]
        entry["asr_allphone"] = [list(recognize_in(a, language, method="allphone").segments) for a in audio]
        entry["pieces"] = [list(phone_loop_pieces(a)) for a in audio]
        results[language] = entry
    takes_of = {language: results[language]["takes"] for language in languages}
    murmured = {window: {language: [murmur_releases(w, t.samples, SAMPLE_RATE, window)
                                    for t, w in zip(takes_of[language], results[language]["english_releases"])]
                         for language in languages} for window in MURMUR_WINDOWS}
    pieces_of = {language: results[language]["pieces"] for language in languages}
    memo: dict[tuple[Recognition, str], dict[str, float]] = {}
    rows = []
    for language in languages:
        entry = results[language]
        takes = entry["takes"]
        others = [other for other in languages if other != language]
        plain = [(t, w) for other in others for t, w in zip(takes_of[other], results[other]["english_releases"])]
        window, shifts = fitted_release(takes_of, murmured, others)
        columns = {column: entry[column] for column in METHODS}
        columns["rounded"] = [bilabial_releases(w, rounded_shifts(plain)) for w in entry["english_releases"]]
        columns["contexts"] = [bilabial_releases(w, fitted_shifts(plain)) for w in entry["english_releases"]]
        columns["murmur"] = murmured[window][language]
        columns["shipped"] = [bilabial_releases(w, shifts) for w in murmured[window][language]]
        fit = [(t, bilabial_releases(w, shifts)) for other in others for t, w in zip(takes_of[other], murmured[window][other])]
        offsets = {name: float(np.median(values)) for name, values in start_errors(fit).items() if len(values) >= 20}
        columns["shipped_offset"] = [with_offsets(w, offsets) for w in columns["shipped"]]
        metrics: dict[str, float] = {}
        for column, segments in columns.items():
            metrics.update(_metrics(column, scores(list(zip(takes, segments)))))
        setting = fitted_recognition(takes_of, pieces_of, [other for other in languages if other != language], memo)
        recognised = {"asr_allphone": entry["asr_allphone"], "asr_loop": _recognised(entry["pieces"], (("delay_ms", 0.0),)),
                      "asr": _recognised(entry["pieces"], setting)}
        for column, segments in recognised.items():
            metrics.update(_metrics(column, scores(list(zip(takes, segments)), starts=False)))
        metrics.update({f"recognition_{name}": value for name, value in setting})
        counts = scores(list(zip(takes, columns["shipped"])))
        metrics.update({"sentences": float(len(takes)), "onsets": counts["onsets"], "starts": counts["starts"],
                        "murmur_window_ms": 1000 * window})
        metrics.update({_key_name(name): 1000 * value for name, value in shifts.items()})
        rows.append(Row("languages", f"held-out language {language}", metrics=metrics, note=NOTE))
    keys = sorted({k for r in rows for k in r.metrics})
    means = {k: float(np.nanmean([r.metrics.get(k, 0.0) for r in rows])) for k in keys}
    window, shifts = fitted_release(takes_of, murmured, languages)  # fitted on all: the shipped constants
    means["murmur_window_ms"] = 1000 * window
    means.update({k: 0.0 for k in keys if k.startswith("release_ms_")})
    means.update({_key_name(name): 1000 * value for name, value in shifts.items()})
    means.update({f"recognition_{name}": value for name, value in fitted_recognition(takes_of, pieces_of, languages, memo)})
    shipped = ", ".join(f"{a}/{b} {1000 * v:+.1f}" for (a, b), v in sorted(BILABIAL_RELEASE_S.items()))
    recognition = ", ".join(f"{k} {v:+.0f}" for k, v in sorted(RECOGNITION_BIAS.items()))
    rows.append(Row("languages", f"held-out languages, mean of {len(rows)}", metrics=means,
                    note=f"murmur_window_ms, release_ms_* and recognition_* here are the fit on every language (shipped: "
                         f"MURMUR_WINDOW_S {1000 * MURMUR_WINDOW_S:.0f} ms; BILABIAL_RELEASE_S ms {shipped}; "
                         f"RECOGNITION_BIAS {recognition}, RECOGNITION_DELAY_S {1000 * RECOGNITION_DELAY_S:.0f} ms)"))
    if not quick:
        rows.append(speed_row())
    return rows
