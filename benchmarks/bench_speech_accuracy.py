"""Speech front end accuracy: forced-alignment boundaries vs flite/espeak ground truth, raw and bias-corrected, per held-out voice; allphone phone error rate; transcript-match scores.

Ground truth is the TTS engines' own phone timing. The per-class start
corrections and the match threshold are fitted on one half of the sentences
(Harvard lists 1, 3, 5) and reported on the other (lists 2, 4), so the
"corrected" numbers are held out. The match threshold also sees espeak-ng
speech: the sentences one by one and joined by short pauses into long clips
(sampled by the match test as :func:`usdface.speech.align.align_audio` does).

The leave-one-voice-out rows hold out a voice as well: for each of
LOVO_VOICES (flite and espeak-ng voices and variants) every calibrated
parameter (the start correction, the acoustic boundary refinement of
:mod:`usdface.speech.refine`) is fitted on the other voices' lists 1, 3, 5
and measured on the held-out voice's lists 2, 4: % of phone starts within
20 / 50 ms, the same for starts other than stops and affricates (espeak-ng
starts those at the release, flite at the closure; their fits use flite
only), and closed recall (frames at 100 fps where the truth's Madsen-4
viseme is ``closed`` and ours is too, over the truth's closed frames), raw,
with the previous calibration's procedure (linear start model on flite slt,
awb, rms), refitted on the other voices, and refitted + refined; and how well
boundary confidence flags the starts missed by 20 ms. The own-voice rows fit
the same parameters on the reported voice's own lists 1, 3, 5, stops
included: what this calibration reaches when it knows the voice it is measured on.
Those takes (audio, truth, raw alignment) are cached under
``benchmarks/.cache/speech_accuracy/``.

Run with ``--write-calibration`` to store the fitted values in
``usdface/speech/data/alignment.toml`` (the alignment start correction fitted
on every leave-one-voice-out voice) and ``refine.toml``, or with
``--write-refinement`` to store only those two and leave the match test's
values alone:

    .venv/bin/python -m benchmarks.bench_speech_accuracy --write-calibration
"""

from __future__ import annotations

import argparse
import difflib
import hashlib
import inspect
import json
import sys
import tempfile
from collections import defaultdict
from dataclasses import asdict, dataclass, fields, replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from usdface import phonemes
from usdface.errors import UsdFaceError
from usdface.speech import (
    acoustic_model,
    adaptation,
    refine,
    sphinx,
    synthesize,
    viterbi,
)
from usdface.speech import features as front_end
from usdface.speech import text as text_module
from usdface.speech.align import (
    align_phones,
    recognise_phones,
    scaled_gap,
    score_gap,
    transcript_match_sums,
)
from usdface.speech.audio import load_audio
from usdface.speech.calibration import DATA_FILE, StartModel, corrected_times
from usdface.speech.sphinx import recognize_phones
from usdface.track import SILENCE, PhonemeSegment, PhonemeTrack
from usdface.visemes import viseme_set

from .harness import Row

# IEEE/Harvard sentences (1969), lists 1-5.
HARVARD = [
    ["The birch canoe slid on the smooth planks.", "Glue the sheet to the dark blue background.",
     "It's easy to tell the depth of a well.", "These days a chicken leg is a rare dish.",
     "Rice is often served in round bowls.", "The juice of lemons makes fine punch.",
     "The box was thrown beside the parked truck.", "The hogs were fed chopped corn and garbage.",
     "Four hours of steady work faced us.", "A large size in stockings is hard to sell."],
    ["The boy was there when the sun rose.", "A rod is used to catch pink salmon.",
     "The source of the huge river is the clear spring.", "Kick the ball straight and follow through.",
     "Help the woman get back to her feet.", "A pot of tea helps to pass the evening.",
     "Smoky fires lack flame and heat.", "The soft cushion broke the man's fall.",
     "The salt breeze came across from the sea.", "The girl at the booth sold fifty bonds."],
    ["The small pup gnawed a hole in the sock.", "The fish twisted and turned on the bent hook.",
     "Press the pants and sew a button on the vest.", "The swan dive was far short of perfect.",
     "The beauty of the view stunned the young boy.", "Two blue fish swam in the tank.",
     "Her purse was full of useless trash.", "The colt reared and threw the tall rider.",
     "It snowed, rained, and hailed the same morning.", "Read verse out loud for pleasure."],
    ["Hoist the load to your left shoulder.", "Take the winding path to reach the lake.",
     "Note closely the size of the gas tank.", "Wipe the grease off his dirty face.",
     "Mend the coat before you go out.", "The wrist was badly strained and hung limp.",
     "The stray cat gave birth to kittens.", "The young girl gave no clear response.",
     "The meal was cooked before the bell rang.", "What joy there is in living."],
    ["A king ruled the state in the early days.", "The ship was torn apart on the sharp reef.",
     "Sickness kept him home the third week.", "The wide road shimmered in the hot sun.",
     "The lazy cow lay in the cool grass.", "Lift the square stone over the fence.",
     "The rope will bind the seven books at once.", "Hop over the fence and plunge in.",
     "The friendly gang left the drug store.", "Mesh wire keeps chicks inside."],
]
TRAIN = [s for i in (0, 2, 4) for s in HARVARD[i]]
TEST = [s for i in (1, 3) for s in HARVARD[i]]
FLITE_VOICES = ("slt", "awb", "rms")
CLASSES = [c.value for c in phonemes.PhonemeClass]
TESTDATA = Path("/usr/share/pocketsphinx/test/data/librivox")
# Long espeak-ng clips: sentences at these rates (words per minute) joined by pauses.
LONG_RATES_WPM = (165, 180, 150, 195)
LONG_PAUSE_S = 0.35
# The power of recognition's score per frame that the match test divides the
# score gap by. 0 (the plain gap) leaves right long espeak-ng pieces at the
# limit; 0.5 and above let wrong espeak-ng sentences through. The row reports
# how well each of SCALE_POWERS separates right from wrong on the training set.
MATCH_POWER = 0.25
SCALE_POWERS = (0.0, 0.25, 0.5, 0.75, 1.0)
Sums = tuple[float, float, int] | None  # alignment score, recognition score, frames; None: no alignment


@dataclass
class Clip:
    """One synthesised sentence with its decodes."""

    voice: str
    sentence: str
    truth: PhonemeTrack
    aligned: list
    recognised: list
    gap_right: float
    gap_wrong: float
    sums_right: Sums
    sums_wrong: Sums


def _sums(aligned: list, recognised: list) -> Sums:
    return sum(p.score for p in aligned), sum(p.score for p in recognised), max(aligned[-1].end if aligned else 0, 1)


def _decode(engine: str, voice: str, sentence: str, wrong: str, folder: Path) -> Clip:
    path = folder / f"{engine}-{voice}-{abs(hash(sentence))}.wav"
    truth = synthesize(sentence, path, engine=engine, voice=voice)
    audio = load_audio(path)
    words = text_module.words(sentence)
    found = align_phones(audio, words)
    reference = recognise_phones(audio)  # the match test's free recognition
    try:
        misaligned = list(align_phones(audio, text_module.words(wrong)).scored)
        gap_wrong, sums_wrong = score_gap(misaligned, reference), _sums(misaligned, reference)
    except Exception:  # noqa: BLE001 - a failed wrong alignment is as far from matching as it gets
        gap_wrong, sums_wrong = -np.inf, None
    recognised = recognize_phones(audio.pcm16())  # pocketsphinx's phone recognition, as usdface recognises without a transcript
    return Clip(voice, sentence, truth, list(found.phones), recognised, score_gap(found.scored, reference), gap_wrong,
                _sums(list(found.scored), reference), sums_wrong)


def _long_sums(sentences: list[str], folder: Path) -> tuple[list[Sums], list[Sums]]:
    """Match-test score sums of two long espeak-ng clips (each half of ``sentences``), with their own and each other's transcript."""
    import soundfile

    halves = [sentences[: len(sentences) // 2], sentences[len(sentences) // 2:]]
    clips = []
    for half_index, half in enumerate(halves):
        parts, rate = [], 16000
        for index, sentence in enumerate(half):
            path = folder / f"long{half_index}-{index}.wav"
            synthesize(sentence, path, engine="espeak-ng", rate=LONG_RATES_WPM[index % len(LONG_RATES_WPM)])
            samples, rate = soundfile.read(path, dtype="float32")
            parts += [samples, np.zeros(int(LONG_PAUSE_S * rate), dtype=np.float32)]
        folder.mkdir(exist_ok=True)
        path = folder / f"long{half_index}.wav"
        soundfile.write(path, np.concatenate(parts), rate, subtype="PCM_16")
        clips.append((load_audio(path), " ".join(half)))
    right = [transcript_match_sums(audio, transcript) for audio, transcript in clips]
    wrong = [transcript_match_sums(audio, clips[1 - index][1]) for index, (audio, _) in enumerate(clips)]
    return right, wrong


def _matches(truth: PhonemeTrack, phones: list, models: dict | None, mode: str) -> list[tuple[str, tuple, float]]:
    """(class, model features, decoded start - true start) for every phone matched by name.

    ``models=None`` gives the raw decoder times; the first segment (start 0) is left out.
    """
    times = corrected_times(phones, mode, models=models or {})
    true = [(s.phoneme, s.start) for s in truth.segments]
    matcher = difflib.SequenceMatcher(None, [p.phoneme for p in phones], [p for p, _ in true], autojunk=False)
    found = []
    for block in matcher.get_matching_blocks():
        for k in range(block.size):
            index = block.a + k
            true_start = true[block.b + k][1]
            if true_start > 0 and index > 0:
                phone = phones[index]
                features = StartModel.features(phones[index - 1], phone)
                found.append((phonemes.phoneme_class(phone.phoneme).value, features, times[index][0] - true_start))
    return found


def _errors(truth: PhonemeTrack, phones: list, models: dict | None, mode: str) -> list[tuple[str, float]]:
    return [(c, e) for c, _, e in _matches(truth, phones, models, mode)]


def _stats(errors: list[float]) -> dict[str, float]:
    values = np.abs(np.array(errors)) if errors else np.array([np.nan])
    return {
        "mae_ms": float(values.mean() * 1000),
        "within20_pct": float((values < 0.02).mean() * 100),
        "within50_pct": float((values < 0.05).mean() * 100),
        "bias_ms": float(np.median(errors) * 1000) if errors else float("nan"),
        "n": float(len(errors)),
    }


def _fit(clips: list[Clip], mode: str) -> dict[str, StartModel]:
    """Per class: a least-squares linear model (alignment) or the median (recognition) of the start error.

    The alignment fit runs twice, the second time without the boundaries the
    first fit misses by more than 50 ms, so a few gross misalignments do not
    pull the model.
    """
    samples: dict[str, list[tuple[tuple, float]]] = defaultdict(list)
    for clip in clips:
        for name, features, error in _matches(clip.truth, clip.aligned if mode == "alignment" else clip.recognised, None, mode):
            samples[name].append((features, error))
    return {phone_class: _start_model(samples.get(phone_class, []), linear=mode == "alignment") for phone_class in CLASSES}


def _start_model(rows: list[tuple[tuple, float]], linear: bool = True) -> StartModel:
    """One class's start model from (features, start error) rows.

    No correction below 5 rows; the median correction below 30 or when not
    ``linear``; else least squares, refitted without the rows it misses by
    more than 50 ms.
    """
    if len(rows) < 5:
        return StartModel()
    target = -np.array([e for _, e in rows])
    if not linear or len(rows) < 30:
        return StartModel(round(float(np.median(target)), 4))
    design = np.array([(1.0, *f) for f, _ in rows])
    weights = np.linalg.lstsq(design, target, rcond=None)[0]
    keep = np.abs(design @ weights - target) < 0.05
    weights = np.linalg.lstsq(design[keep], target[keep], rcond=None)[0]
    return StartModel(*(round(float(w), 5) for w in weights))


def _phone_error_rate(truth: PhonemeTrack, recognised: list) -> tuple[float, float]:
    said = [s.phoneme for s in truth.speech()]
    heard = [p.phoneme for p in recognised if p.phoneme != SILENCE]
    row = list(range(len(heard) + 1))
    for i, x in enumerate(said, 1):
        previous, row[0] = row[0], i
        for j, y in enumerate(heard, 1):
            previous, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, previous + (x != y))
    matched = sum(b.size for b in difflib.SequenceMatcher(None, said, heard, autojunk=False).get_matching_blocks())
    return row[-1] / len(said), matched / len(said)


def _human_scores() -> tuple[list[tuple[float, Sums]], list[tuple[float, Sums]]]:
    """(score gap, match-test score sums) of the pocketsphinx-testdata librivox recordings, right and shifted transcripts."""
    listing = TESTDATA / "transcription"
    if not listing.is_file():
        return [], []
    items = []
    for line in listing.read_text().splitlines():
        body, _, name = line.replace("<s>", "").replace("</s>", "").rpartition("(")
        items.append((TESTDATA / f"{name.strip(') ')}.wav", body.strip()))
    right, wrong = [], []
    for index, (path, transcript) in enumerate(items):
        audio = load_audio(path)
        recognised = recognise_phones(audio)
        other = items[(index + 1) % len(items)][1]
        aligned = list(align_phones(audio, transcript.split()).scored)
        right.append((score_gap(aligned, recognised), _sums(aligned, recognised)))
        try:
            misaligned = list(align_phones(audio, other.split()).scored)
            wrong.append((score_gap(misaligned, recognised), _sums(misaligned, recognised)))
        except Exception:  # noqa: BLE001
            wrong.append((-np.inf, None))
    return right, wrong


def measure(quick: bool) -> tuple[list[Row], dict]:
    """The rows, and the calibration fitted on the training sentences."""
    train = TRAIN[:6] if quick else TRAIN
    test = TEST[:6] if quick else TEST
    voices = FLITE_VOICES[:1] if quick else FLITE_VOICES
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="usdface-bench-") as scratch:
        folder = Path(scratch)

        def clips(engine: str, voice: str, sentences: list[str]) -> list[Clip]:
            return [_decode(engine, voice, s, sentences[(i + 1) % len(sentences)], folder) for i, s in enumerate(sentences)]

        train_clips = [c for v in voices for c in clips("flite", v, train)]
        test_clips = {v: clips("flite", v, test) for v in voices}
        espeak_clips = clips("espeak-ng", "en-us", test)
        espeak_train = clips("espeak-ng", "en-us", train)
        long_train_right, long_train_wrong = _long_sums(train, folder / "train")
        long_test_right, long_test_wrong = _long_sums(test, folder / "test")
    alignment_table = _fit(train_clips, "alignment")
    recognition_table = _fit(train_clips, "recognition")

    pooled = defaultdict(lambda: defaultdict(list))
    for label, group in [*((f"flite {v}", c) for v, c in test_clips.items()), ("espeak-ng en-us", espeak_clips)]:
        raw = [e for c in group for _, e in _errors(c.truth, c.aligned, None, "alignment")]
        fixed = [e for c in group for _, e in _errors(c.truth, c.aligned, alignment_table, "alignment")]
        before, after = _stats(raw), _stats(fixed)
        rates = [_phone_error_rate(c.truth, c.recognised) for c in group]
        rows.append(Row(
            "speech_accuracy", f"align {label} ({len(group)} held-out sentences)",
            metrics={"raw_within20_pct": before["within20_pct"], "raw_within50_pct": before["within50_pct"],
                     "raw_mae_ms": before["mae_ms"], "raw_bias_ms": before["bias_ms"],
                     "within20_pct": after["within20_pct"], "within50_pct": after["within50_pct"], "mae_ms": after["mae_ms"],
                     "bias_ms": after["bias_ms"], "boundaries": before["n"]},
            ratios={"within20_after/before": after["within20_pct"] / before["within20_pct"]},
            note="goal on flite voices: >= 90 % within 20 ms, >= 97 % within 50 ms",
        ))
        rows.append(Row(
            "speech_accuracy", f"allphone {label}",
            metrics={"phone_error_rate": float(np.mean([r for r, _ in rates])), "phones_recognised_pct": float(np.mean([a for _, a in rates]) * 100)},
            note="phone recognition without a transcript",
        ))
        if label.startswith("flite"):
            for clip in group:
                for phone_class, error in _errors(clip.truth, clip.aligned, None, "alignment"):
                    pooled[phone_class]["raw"].append(error)
                for phone_class, error in _errors(clip.truth, clip.aligned, alignment_table, "alignment"):
                    pooled[phone_class]["fixed"].append(error)
    for phone_class in CLASSES:
        if not pooled[phone_class]["raw"]:
            continue
        before, after = _stats(pooled[phone_class]["raw"]), _stats(pooled[phone_class]["fixed"])
        rows.append(Row(
            "speech_accuracy", f"align flite, class {phone_class}",
            metrics={"raw_bias_ms": before["bias_ms"], "raw_within20_pct": before["within20_pct"],
                     "within20_pct": after["within20_pct"], "within50_pct": after["within50_pct"],
                     "intercept_ms": alignment_table[phone_class].intercept * 1000, "boundaries": before["n"]},
        ))

    human_right, human_wrong = _human_scores() if not quick else ([], [])
    # Per-phone confidence: score gaps of flite and human speech.
    right_all = [c.gap_right for c in train_clips] + [g for g, _ in human_right]
    wrong_all = [w for w in [c.gap_wrong for c in train_clips] + [g for g, _ in human_wrong] if np.isfinite(w)]
    threshold = round((min(right_all) + max(wrong_all)) / 2, 2) if wrong_all else round(min(right_all) - 1, 2)
    typical = float(np.median(right_all))
    # The match test: scaled score gaps of flite, espeak-ng (short and long) and human speech.
    sums_right = [c.sums_right for c in train_clips + espeak_train] + long_train_right + [m for _, m in human_right]
    sums_wrong = [c.sums_wrong for c in train_clips + espeak_train] + long_train_wrong + [m for _, m in human_wrong]
    power = MATCH_POWER
    right_scores, wrong_scores = _scores(sums_right, power), [w for w in _scores(sums_wrong, power) if np.isfinite(w)]
    limit = round((min(right_scores) + max(wrong_scores)) / 2, 2) if wrong_scores else round(min(right_scores) * 2, 2)
    held = {"flite": [c for g in test_clips.values() for c in g], "espeak": espeak_clips}
    metrics = {"power": power, "right_min": min(right_scores), "right_median": float(np.median(right_scores)),
               "wrong_max": max(wrong_scores) if wrong_scores else float("nan"), "threshold": limit}
    metrics.update({f"wrong_max/right_min_p{p:g}": _separation(sums_right, sums_wrong, p) for p in SCALE_POWERS})
    held_right = [c.sums_right for g in held.values() for c in g] + long_test_right
    held_wrong = [c.sums_wrong for g in held.values() for c in g] + long_test_wrong
    metrics["held_out_right_accepted_pct"] = 100 * float(np.mean([r >= limit for r in _scores(held_right, power)]))
    metrics["held_out_wrong_rejected_pct"] = 100 * float(np.mean([w < limit for w in _scores(held_wrong, power)]))
    for name, right_sums, wrong_sums in [*((n, [c.sums_right for c in g], [c.sums_wrong for c in g]) for n, g in held.items()),
                                         ("long_espeak", long_test_right, long_test_wrong)]:
        metrics[f"{name}_right_accepted_pct"] = 100 * float(np.mean([r >= limit for r in _scores(right_sums, power)]))
        metrics[f"{name}_wrong_rejected_pct"] = 100 * float(np.mean([w < limit for w in _scores(wrong_sums, power)]))
    rows.append(Row(
        "speech_accuracy", "transcript match test (scaled score gap to free recognition)",
        metrics=metrics,
        note="fitted on flite and espeak-ng training sentences, two long espeak-ng clips of them and the "
             "pocketsphinx-testdata librivox recordings; held out: lists 2 and 4 short and as two long espeak-ng clips",
    ))
    recognition_accuracy = float(np.mean([_phone_error_rate(c.truth, c.recognised)[1] for c in train_clips]))
    calibration = {
        "alignment": alignment_table,
        "recognition": recognition_table,
        "recognition_scale_power": power,
        "min_match_score": limit,
        "min_score_gap": threshold,
        "confidence_centre": threshold,
        "confidence_width": round(max(0.05, (typical - threshold) / 4), 2),
        "recognition_confidence": round(recognition_accuracy, 2),
    }
    return rows, calibration


def _scores(sums: list[Sums], power: float) -> list[float]:
    """Match scores (scaled gaps; -inf where nothing aligned)."""
    return [-np.inf if s is None else scaled_gap(*s, power) for s in sums]


def _separation(right: list[Sums], wrong: list[Sums], power: float) -> float:
    """How far apart right and wrong scores lie: the highest wrong one over the lowest right one (> 1 when they part)."""
    right_scores, wrong_scores = _scores(right, power), [w for w in _scores(wrong, power) if np.isfinite(w)]
    return max(wrong_scores) / min(right_scores) if wrong_scores and min(right_scores) < 0 else float("inf")


# ---------------------------------------------------------------------------
# Leave one voice out: every calibrated parameter is fitted on all the voices
# but one (their lists 1, 3, 5) and measured on the one left out (lists 2, 4).

CACHE = Path(__file__).resolve().parent / ".cache" / "speech_accuracy"
LOVO_VOICES = (
    ("flite", "slt"), ("flite", "awb"), ("flite", "rms"), ("flite", "kal16"),
    ("espeak-ng", "en-us"), ("espeak-ng", "en-gb"), ("espeak-ng", "en-us+m3"), ("espeak-ng", "en-us+f2"),
    ("espeak-ng", "en-gb-x-rp+m1"), ("espeak-ng", "en-us-nyc+f4"),
)
QUICK_VOICES = (("flite", "slt"), ("flite", "awb"), ("espeak-ng", "en-us"))
# espeak-ng starts a stop or affricate at its release (the closure's silence
# ends the phone before), flite at its closure, as phonetic labelling does and
# as the lips need (P B M close at the closure). Starts of these classes are
# fitted on the engines named here only; every engine is measured.
STOP_CLASSES = ("plosive", "affricate")
STOP_TRUTH_ENGINES = ("flite",)
# The refinement's search: detectors x context x search radius x penalty.
REFINE_CONTEXTS_S = (0.005, 0.01, 0.02)
REFINE_SEARCHES_S = (0.01, 0.02, 0.03)
REFINE_PENALTIES = (0.0, 0.5, 1.0, 2.0, 4.0)
REFINE_MIN_PAIR = 80  # boundaries a class pair needs for its own model (else its second class's)
# The detectors offered per class of the phone that starts at the boundary,
# from what marks its start: a stop's closure drops the energy, frication
# raises the high band, a nasal's murmur drops it, a vowel's onset raises the
# energy or the voicing band; any change shows in the spectrum.
REFINE_ALLOWED: dict[str, tuple[str, ...]] = {
    "plosive": ("energy_drop", "spectrum"), "affricate": ("energy_drop", "spectrum"),
    "fricative": ("high_rise", "spectrum"), "nasal": ("spectrum", "high_drop"), "silence": ("energy_drop",),
    "unitary": ("spectrum", "energy_rise", "low_rise"), "diphthong": ("spectrum", "energy_rise", "low_rise"),
    "liquid": ("spectrum",), "glide": ("spectrum",),
}
CLOSED = viseme_set("madsen4")
FLAG_BELOW = 0.5  # boundary confidence under which a start is flagged for a person to look at
CLOSED_FPS = 100


@dataclass(eq=False)
class Take:
    """One sentence spoken by one voice: the engine's phone times and the raw forced alignment."""

    engine: str
    voice: str
    sentence: str
    train: bool
    truth: PhonemeTrack
    phones: list[sphinx.Phone]
    wav: Path

    @property
    def speaker(self) -> str:
        return f"{self.engine} {self.voice}"

    def samples(self) -> tuple[np.ndarray, int]:
        audio = load_audio(self.wav)
        return audio.samples, audio.sample_rate


def _source_key(*modules) -> str:
    """A digest of the modules' source files and the calibration data, so a cached decode is redone when they change."""
    digest = hashlib.sha1()
    for module in modules:
        digest.update(Path(module.__file__).read_bytes())
    return digest.hexdigest()[:12]


def _take(engine: str, voice: str, sentence: str, train: bool) -> Take | None:
    """A take from the cache, synthesised and aligned (one piece, as align_audio aligns a short line) when absent.

    None when no alignment fits.
    """
    source = _source_key(sphinx, inspect.getmodule(align_phones), viterbi, acoustic_model, adaptation, front_end)
    key = hashlib.sha1(f"{engine}|{voice}|{sentence}|{sphinx.version()}|{source}".encode()).hexdigest()[:16]
    folder = CACHE / f"{engine}-{voice}"
    folder.mkdir(parents=True, exist_ok=True)
    wav, meta = folder / f"{key}.wav", folder / f"{key}.json"
    if meta.is_file() and wav.is_file():
        data = json.loads(meta.read_text())
    else:
        truth = synthesize(sentence, wav, engine=engine, voice=voice)
        words = text_module.words(sentence)
        try:
            phones = [asdict(p) for p in align_phones(load_audio(wav), words).phones]
        except UsdFaceError:
            phones = None
        data = {"truth": truth.to_json(None), "phones": phones}
        meta.write_text(json.dumps(data))
    if not data["phones"]:
        return None
    return Take(engine, voice, sentence, train, PhonemeTrack.from_json(data["truth"]),
                [sphinx.Phone(**p) for p in data["phones"]], wav)


def _takes(quick: bool) -> tuple[list[Take], int]:
    """The takes of every voice (train: lists 1, 3, 5; test: 2, 4) and how many failed to align."""
    voices = QUICK_VOICES if quick else LOVO_VOICES
    train, test = (TRAIN[:6], TEST[:6]) if quick else (TRAIN, TEST)
    takes, failed = [], 0
    for engine, voice in voices:
        for sentences, is_train in ((train, True), (test, False)):
            for sentence in sentences:
                take = _take(engine, voice, sentence, is_train)
                failed += take is None
                if take is not None:
                    takes.append(take)
    return takes, failed


def _matched(take: Take, names: list[str] | None = None) -> list[tuple[int, float]]:
    """(index, true start) of every aligned phone (of ``names``, default the take's phones) matched by name to the truth.

    The first phone and starts at zero are left out.
    """
    true = [(s.phoneme, s.start) for s in take.truth.segments]
    names = [p.phoneme for p in take.phones] if names is None else names
    matcher = difflib.SequenceMatcher(None, names, [p for p, _ in true], autojunk=False)
    found = []
    for block in matcher.get_matching_blocks():
        for k in range(block.size):
            index, true_start = block.a + k, true[block.b + k][1]
            if true_start > 0 and index > 0:
                found.append((index, true_start))
    return found


def _fitted_pairs(take: Take, stop_engines: tuple[str, ...] = STOP_TRUTH_ENGINES) -> list[tuple[int, float]]:
    """The matched starts a fit may use: stop and affricate starts only from ``stop_engines`` (see STOP_TRUTH_ENGINES)."""
    if take.engine in stop_engines:
        return _matched(take)
    return [(i, t) for i, t in _matched(take) if phonemes.phoneme_class(take.phones[i].phoneme).value not in STOP_CLASSES]


def _segments(take: Take, models: dict | None) -> list[PhonemeSegment]:
    """The take's phones as segments with the start correction ``models`` (None: the calibration file's; {}: raw)."""
    times = corrected_times(take.phones, "alignment", models=models)
    return [PhonemeSegment(p.phoneme, start, end) for p, (start, end) in zip(take.phones, times)]


def _closed(segments, times: np.ndarray) -> np.ndarray:
    """Whether the lips are closed (Madsen-4 ``closed``) at each of ``times``."""
    starts = np.array([s.start for s in segments])
    index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(segments) - 1)
    closed = np.array([CLOSED.phoneme_to_viseme.get(s.phoneme) == CLOSED.closed for s in segments])
    ends = np.array([s.end for s in segments])
    return closed[index] & (times < ends[index])


def _summary(takes: list[Take], segments: dict[int, list[PhonemeSegment]]) -> dict[str, float]:
    """Within 20 / 50 ms (all matched starts, and those not of stops), closed recall and precision at 100 fps, boundaries."""
    errors, classes, truth_closed, hits, ours_closed = [], [], 0, 0, 0
    for take in takes:
        ours = segments[id(take)]
        for index, true_start in _matched(take, [s.phoneme for s in ours]):
            errors.append(ours[index].start - true_start)
            classes.append(phonemes.phoneme_class(ours[index].phoneme).value)
        times = (np.arange(int(take.truth.duration * CLOSED_FPS)) + 0.5) / CLOSED_FPS
        truth = _closed(take.truth.segments, times)
        said = _closed(ours, times)
        truth_closed += int(truth.sum())
        ours_closed += int(said.sum())
        hits += int((truth & said).sum())
    error = np.abs(np.array(errors))
    other = error[[c not in STOP_CLASSES for c in classes]]
    return {"within20_pct": float((error < 0.02).mean() * 100), "within50_pct": float((error < 0.05).mean() * 100),
            "closed_recall_pct": 100.0 * hits / max(truth_closed, 1), "closed_precision_pct": 100.0 * hits / max(ours_closed, 1),
            "nonstop_within20_pct": float((other < 0.02).mean() * 100),
            "boundaries": float(error.size)}


def fit_start_models(takes: list[Take], stop_engines: tuple[str, ...] = STOP_TRUTH_ENGINES) -> dict[str, StartModel]:
    """Per class, the least-squares linear start model (refitted without the boundaries it misses by 50 ms)."""
    samples: dict[str, list[tuple[tuple, float]]] = defaultdict(list)
    for take in takes:
        for index, true_start in _fitted_pairs(take, stop_engines):
            phone = take.phones[index]
            samples[phonemes.phoneme_class(phone.phoneme).value].append(
                (StartModel.features(take.phones[index - 1], phone), phone.start * sphinx.FRAME_S - true_start))
    return {phone_class: _start_model(samples.get(phone_class, [])) for phone_class in CLASSES}


@dataclass
class _Boundaries:
    """The training boundaries of one model key, with every detector's curve at the candidate hops."""

    speaker: list[str]
    engine: list[str]
    start: list[float]
    low: list[float]
    high: list[float]
    truth: list[float]
    candidates: list[np.ndarray]
    valid: list[np.ndarray]
    curves: list[dict[tuple[str, float], np.ndarray]]


def _boundary_table(takes: list[Take], start_models: dict, features: dict[int, refine.Features],
                    stop_engines: tuple[str, ...] = STOP_TRUTH_ENGINES) -> dict[str, _Boundaries]:
    radius = int(round(refine.MAX_SHIFT_S / refine.HOP_S))
    table: dict[str, _Boundaries] = {}
    for take in takes:
        segments = _segments(take, start_models)
        truth = dict(_fitted_pairs(take, stop_engines))
        feats = features[id(take)]
        curves = {(d, c): refine.detector_curve(feats, d, c) for d in refine.DETECTORS[1:] for c in REFINE_CONTEXTS_S}
        for index in refine.boundaries(segments):
            if index not in truth:
                continue
            start = segments[index].start
            low, high = refine._limits(segments, index)
            hops = np.arange(int(round(start / refine.HOP_S)) - radius, int(round(start / refine.HOP_S)) + radius + 1)
            times = hops * refine.HOP_S
            valid = (hops >= 0) & (hops < feats.hops) & (times >= low - 1e-9) & (times <= high + 1e-9)
            clipped = np.clip(hops, 0, max(feats.hops - 1, 0))
            for key in refine.boundary_key(segments[index - 1], segments[index]):
                rows = table.setdefault(key, _Boundaries(*([] for _ in range(9))))
                rows.speaker.append(take.speaker)
                rows.engine.append(take.engine)
                rows.start.append(start)
                rows.low.append(low)
                rows.high.append(high)
                rows.truth.append(truth[index])
                rows.candidates.append(times)
                rows.valid.append(valid)
                rows.curves.append({k: v[clipped] for k, v in curves.items()})
    return table


def _targets(curve: np.ndarray, candidates: np.ndarray, valid: np.ndarray, start: np.ndarray,
             search: float, penalty: float) -> np.ndarray:
    """The candidate time of each boundary with the best detector score less the movement penalty (as refine does)."""
    distance = np.abs(candidates - start[:, None])
    score = np.where(valid & (distance <= search + 1e-9), curve - penalty * distance / 0.01, -np.inf)
    pick = np.argmax(score, axis=1)
    found = np.isfinite(score[np.arange(pick.size), pick])
    return np.where(found, candidates[np.arange(pick.size), pick], start)


def fit_refinement(takes: list[Take], start_models: dict, features: dict[int, refine.Features],
                   stop_engines: tuple[str, ...] = STOP_TRUTH_ENGINES) -> dict[str, refine.BoundaryModel]:
    """Per boundary key, the detector, context, search radius and penalty (then the median offset) that best place starts.

    The score is the gain in starts within 20 ms (plus 0.3 per start within
    10 ms) over leaving the boundary where the start correction put it,
    averaged per engine so no engine outweighs another. A class pair gets its
    own model with at least REFINE_MIN_PAIR boundaries and a gain; a class
    without a gain gets ``"none"`` (left alone). Each model carries its
    reliability: the share of the training starts it places within 20 ms.
    """
    models: dict[str, refine.BoundaryModel] = {}
    for key, rows in _boundary_table(takes, start_models, features, stop_engines).items():
        if ">" in key and len(rows.start) < REFINE_MIN_PAIR:
            continue
        start, low, high, truth = (np.array(v) for v in (rows.start, rows.low, rows.high, rows.truth))
        candidates, valid = np.stack(rows.candidates), np.stack(rows.valid)
        engines = [np.array(rows.engine) == e for e in sorted(set(rows.engine))]

        def hits(placed: np.ndarray) -> np.ndarray:
            error = np.abs(placed - truth)
            return (error < 0.02) + 0.3 * (error < 0.01)

        def placed(target: np.ndarray) -> tuple[np.ndarray, float]:
            residual = truth - target
            near = np.abs(residual) < 0.05
            offset = round(float(np.median(residual[near])), 3) if near.any() else 0.0
            return np.clip(target + offset, low, high), offset

        base = hits(start)
        best = (1e-9, refine.BoundaryModel("none"), np.clip(start, low, high))
        trials = [(refine.BoundaryModel("none"), start)]
        for detector in REFINE_ALLOWED.get(key.split(">")[-1], refine.DETECTORS[1:]):
            for context in REFINE_CONTEXTS_S:
                curve = np.stack([c[(detector, context)] for c in rows.curves])
                for search in REFINE_SEARCHES_S:
                    for penalty in REFINE_PENALTIES:
                        trials.append((refine.BoundaryModel(detector, search, context, penalty),
                                       _targets(curve, candidates, valid, start, search, penalty)))
        for model, target in trials:
            where, offset = placed(target)
            value = float(np.mean([(hits(where) - base)[e].mean() for e in engines]))
            if value > best[0] + 1e-9:
                best = (value, replace(model, offset_s=offset), where)
        _, chosen, where = best
        if ">" in key and chosen.detector == "none" and not chosen.offset_s:
            continue  # the class model serves this pair
        within = np.abs(where - truth) < 0.02
        models[key] = replace(chosen, reliability=round(float(np.mean([within[e].mean() for e in engines])), 3))
    return models


def _refined(take: Take, start_models: dict, models: dict) -> list[PhonemeSegment]:
    samples, rate = take.samples()
    return refine.refine_segments(samples, rate, _segments(take, start_models), models)


def _flag_metrics(takes: list[Take], segments: dict[int, list[PhonemeSegment]], models: dict) -> dict[str, float]:
    """How well :func:`usdface.speech.refine.boundary_confidence` below FLAG_BELOW flags the starts missed by 20 ms or more."""
    flagged, missed, values = [], [], []
    for take in takes:
        ours = segments[id(take)]
        confidence = refine.boundary_confidence(*take.samples(), ours, models)
        for index, true_start in _matched(take):
            values.append(confidence[index])
            flagged.append(confidence[index] < FLAG_BELOW)
            missed.append(abs(ours[index].start - true_start) >= 0.02)
    flagged_array, missed_array, value_array = np.array(flagged), np.array(missed), np.array(values)
    # the chance that a missed start has lower confidence than a hit one (ties count half)
    low, high = value_array[missed_array], value_array[~missed_array]
    auc = float((low[:, None] < high[None, :]).mean() + 0.5 * (low[:, None] == high[None, :]).mean()) if low.size and high.size else float("nan")

    def rate(mask: np.ndarray) -> float:
        return float(missed_array[mask].mean() * 100) if mask.any() else float("nan")

    return {"flag_auc": auc, "flagged_pct": float(flagged_array.mean() * 100), "missed_when_flagged_pct": rate(flagged_array),
            "missed_when_not_flagged_pct": rate(~flagged_array)}


def _pipeline_track(take: Take) -> PhonemeTrack:
    """:func:`usdface.speech.align.align_audio` of the take, cached while the speech modules and calibration stay the same."""
    import importlib

    align, calibration, chunking = (importlib.import_module(f"usdface.speech.{m}") for m in ("align", "calibration", "chunking"))
    key = _source_key(align, sphinx, chunking, calibration, refine)
    key = hashlib.sha1(f"{key}|{DATA_FILE.read_bytes()!r}|{refine.DATA_FILE.read_bytes()!r}|{take.wav.name}".encode()).hexdigest()[:16]
    path = take.wav.parent / f"track-{key}.json"
    if path.is_file():
        return PhonemeTrack.from_json(path.read_text())
    track = align.align_audio(load_audio(take.wav), take.sentence, workers=1)
    path.write_text(track.to_json(None))
    return track


def pipeline_rows(takes: list[Take]) -> list[Row]:
    """align_audio as shipped (start correction and refinement included) on every voice's lists 2, 4.

    The shipped models were fitted on every voice's lists 1, 3, 5, so these
    voices are not held out: the rows check the real pipeline (pieces,
    offsets, silence merging, the refinement hook), not generalisation.
    """
    rows = []
    for speaker in dict.fromkeys(t.speaker for t in takes):
        test = [t for t in takes if t.speaker == speaker and not t.train]
        summary = _summary(test, {id(t): list(_pipeline_track(t).segments) for t in test})
        metrics = {f"align_audio_{k}": v for k, v in summary.items() if k != "boundaries"}
        rows.append(Row("speech_accuracy", f"align_audio, {speaker} ({len(test)} sentences)", metrics=metrics,
                        note="shipped calibration and refinement; voices seen in fitting, sentences not"))
    return rows


def own_voice_rows(takes: list[Take], features: dict[int, refine.Features]) -> list[Row]:
    """Each voice's lists 2, 4 with the start correction and refinement fitted on its own lists 1, 3, 5.

    Every start of the voice is fitted, stops included, against its own
    engine's convention. No user has such a fit (it needs the voice's true
    phone times), so it bounds what these corrections can do on a voice they
    have not seen; what it still misses within 20 ms is the aligner's spread.
    """
    rows, engines = [], tuple(sorted({t.engine for t in takes}))
    for speaker in dict.fromkeys(t.speaker for t in takes):
        fit = [t for t in takes if t.speaker == speaker and t.train]
        test = [t for t in takes if t.speaker == speaker and not t.train]
        start_models = fit_start_models(fit, engines)
        refine_models = fit_refinement(fit, start_models, features, engines)
        summary = _summary(test, {id(t): _refined(t, start_models, refine_models) for t in test})
        rows.append(Row("speech_accuracy", f"own-voice fit {speaker} ({len(test)} sentences)",
                        metrics={k: v for k, v in summary.items() if k != "boundaries"},
                        note="start correction and refinement fitted on this voice's lists 1, 3, 5 (stops included): "
                             "what the calibration reaches knowing the voice"))
    means = {k: float(np.mean([r.metrics[k] for r in rows])) for k in rows[0].metrics} if rows else {}
    rows.append(Row("speech_accuracy", f"own-voice fit, mean of {len(rows)}", metrics=means,
                    note="mean over the own-voice fit rows; goal for held-out voices >= 90 / 97 % within 20 / 50 ms"))
    return rows


def leave_one_voice_out(quick: bool) -> tuple[list[Row], dict[str, StartModel], dict[str, refine.BoundaryModel]]:
    """The per held-out voice rows, and the start and refinement models fitted on every voice."""
    takes, failed = _takes(quick)
    features = {}
    for take in takes:
        features[id(take)] = refine.features(*take.samples())
    rows = []
    speakers = list(dict.fromkeys(t.speaker for t in takes))
    for speaker in speakers:
        fit = [t for t in takes if t.speaker != speaker and t.train]
        test = [t for t in takes if t.speaker == speaker and not t.train]
        start_models = fit_start_models(fit)
        refine_models = fit_refinement(fit, start_models, features)
        before = fit_start_models([t for t in fit if t.engine == "flite" and t.voice in FLITE_VOICES])
        columns = {
            "raw": {id(t): _segments(t, {}) for t in test},
            "before": {id(t): _segments(t, before) for t in test},
            "refit": {id(t): _segments(t, start_models) for t in test},
            "refined": {id(t): _refined(t, start_models, refine_models) for t in test},
        }
        metrics = {}
        for name, segments in columns.items():
            summary = _summary(test, segments)
            metrics.update({f"{name}_{k}": v for k, v in summary.items() if k != "boundaries"})
        metrics["boundaries"] = summary["boundaries"]
        metrics.update(_flag_metrics(test, columns["refined"], refine_models))
        rows.append(Row(
            "speech_accuracy", f"held-out voice {speaker} ({len(test)} sentences)", metrics=metrics,
            ratios={"refined/raw within20": metrics["refined_within20_pct"] / metrics["raw_within20_pct"]},
            note="fitted without this voice; raw = decoder, before = linear start model on flite slt, awb, rms (the "
                 "previous calibration), refit = linear start model on the other voices, refined = refit + acoustic "
                 "refinement; flag_* = boundary_confidence < 0.5; goal >= 90 / 97 % within 20 / 50 ms, >= 90 % closed recall",
        ))
    all_train = [t for t in takes if t.train]
    start_models = fit_start_models(all_train)
    refine_models = fit_refinement(all_train, start_models, features)
    means = {k: float(np.mean([r.metrics[k] for r in rows])) for k in rows[0].metrics if k != "boundaries"}
    rows.append(Row("speech_accuracy", f"held-out voices, mean of {len(rows)}", metrics={**means, "unaligned_takes": float(failed)},
                    note="mean over the held-out voice rows"))
    rows += own_voice_rows(takes, features)
    rows += pipeline_rows(takes)
    return rows, start_models, refine_models


def run(quick: bool) -> list[Row]:
    return measure(quick)[0] + leave_one_voice_out(quick)[0]


def write_calibration(calibration: dict, path: Path = DATA_FILE) -> None:
    """Store fitted values in the calibration data file, with how they were measured."""
    from usdface.fileio import atomic_write_text

    table = _start_table

    stamp = datetime.now(UTC).strftime("%Y-%m-%d")
    atomic_write_text(path, f"""# Calibration of forced alignment and phone recognition (usdface.speech.calibration).
#
# Measured {stamp} with
#     .venv/bin/python -m benchmarks.bench_speech_accuracy --write-calibration
# on flite voices {", ".join(FLITE_VOICES)} speaking Harvard sentence lists 1, 3 and 5
# (ground truth: flite's own phone times); the benchmark reports the effect on
# lists 2 and 4, which the fit never saw.

{_start_header()}
[alignment.start_correction]
{table(calibration["alignment"])}

[recognition.start_correction]
{table(calibration["recognition"])}

# Transcript match test (usdface.speech.align.match_score): the score gap per
# 10 ms frame (natural log) between the alignment's first pass and free
# recognition by the phone loop over the sampled frames, divided by recognition's own score per frame (magnitude) to
# recognition_scale_power: speech the acoustic model fits badly (espeak-ng)
# widens the gap of right transcripts too. With power 0 (the plain gap) right
# long espeak-ng pieces fall to the limit, with 0.5 and more wrong espeak-ng
# sentences pass it (benchmarks/bench_speech_accuracy.py). The limit is
# midway between the lowest right and the highest wrong score: flite and
# espeak-ng sentences (lists 1, 3, 5) each with the next one's transcript, two
# long espeak-ng clips of them joined by {LONG_PAUSE_S} s pauses each with the
# other's transcript, and the pocketsphinx-testdata librivox recordings with
# shifted transcripts.
[match]
recognition_scale_power = {calibration["recognition_scale_power"]}
min_match_score = {calibration["min_match_score"]:.2f}
# The mean score per 10 ms frame of the alignment's first pass minus that of
# free recognition by the phone loop (natural log), midway between the lowest right and the
# highest wrong gap of the flite sentences and the librivox recordings.
min_score_gap = {calibration["min_score_gap"]:.2f}
# Per-phone confidence: a logistic of the phone's own score gap, 0.5 at the
# limit, a quarter of the way to the typical right score per width.
confidence_centre = {calibration["confidence_centre"]:.2f}
confidence_width = {calibration["confidence_width"]:.2f}

# Confidence given to recognised phones: the fraction of the true phones that
# pocketsphinx's allphone recognition finds (training sentences).
[recognition]
confidence = {calibration["recognition_confidence"]:.2f}
""")


def _start_table(models: dict[str, StartModel]) -> str:
    lines = []
    for name, model in models.items():
        values = {f.name: getattr(model, f.name) for f in fields(StartModel)}
        kept = {k: v for k, v in values.items() if v or k == "intercept"}
        lines.append(f"{name} = {{ " + ", ".join(f"{k} = {v:.5f}" for k, v in kept.items()) + " }")
    return "\n".join(lines)


START_HEADER = """# Per phone class, the model of seconds added to a phone's start as the
# aligner (alignment) or pocketsphinx (recognition) reports it (weights per
# frame; see usdface.speech.calibration):
# a least-squares fit of minus the start error for alignment, the median for
# recognition. The boundary between two phones moves with the second's start.
# The alignment models are fitted on all the voices of the leave-one-voice-out
# benchmark, Harvard lists 1, 3, 5 (stop and affricate starts on flite only:
# espeak-ng puts them at the release):
#     flite {flite}
#     espeak-ng {espeak}"""


def _start_header() -> str:
    return START_HEADER.format(flite=", ".join(v for e, v in LOVO_VOICES if e == "flite"),
                               espeak=", ".join(v for e, v in LOVO_VOICES if e != "flite"))


def write_start_correction(models: dict[str, StartModel], path: Path = DATA_FILE) -> None:
    """Replace only the alignment start correction (and its comment) in the calibration data file."""
    from usdface.fileio import atomic_write_text

    text = path.read_text()
    head, rest = text.split("[alignment.start_correction]\n", 1)
    _, tail = rest.split("\n\n[recognition.start_correction]", 1)
    comment_start = head.rindex("# Per phone class")
    head = head[:comment_start] + _start_header() + "\n"
    atomic_write_text(path, f"{head}[alignment.start_correction]\n{_start_table(models)}\n\n[recognition.start_correction]{tail}")


def write_refinement(models: dict[str, refine.BoundaryModel], path: Path = refine.DATA_FILE) -> None:
    """Store the fitted boundary refinement models (usdface.speech.refine) with how they were measured."""
    from usdface.fileio import atomic_write_text

    stamp = datetime.now(UTC).strftime("%Y-%m-%d")
    lines = []
    for key, model in sorted(models.items(), key=lambda kv: (">" in kv[0], kv[0])):
        name = f'"{key}"' if ">" in key else key
        lines.append(f'{name} = {{ detector = "{model.detector}", search_ms = {model.search_s * 1000:g}, '
                     f"context_ms = {model.context_s * 1000:g}, penalty = {model.penalty:g}, offset_ms = {model.offset_s * 1000 + 0.0:g}, "
                     f"reliability = {model.reliability:g} }}")
    body = "\n".join(lines)
    atomic_write_text(path, f"""# Acoustic refinement of aligned phone boundaries (usdface.speech.refine).
#
# Measured {stamp} with
#     .venv/bin/python -m benchmarks.bench_speech_accuracy --write-refinement
# (or --write-calibration) on Harvard lists 1, 3 and 5 spoken by
#     flite {", ".join(v for e, v in LOVO_VOICES if e == "flite")}
#     espeak-ng {", ".join(v for e, v in LOVO_VOICES if e != "flite")}
# (truth: the engines' own phone times; stop and affricate starts from flite
# only, as espeak-ng puts them at the release), on top of the start
# correction in alignment.toml. The benchmark's leave-one-voice-out rows fit
# the same way without the voice they report.
#
# One model per boundary: "<previous class>><class>" where that pair had at
# least {REFINE_MIN_PAIR} training boundaries, else "<class>" of the phone that starts
# there. detector: the change looked for; search_ms: how far from the
# aligner's boundary; context_ms: the length averaged either side; penalty:
# dB one 10 ms of movement costs; offset_ms: added after. Picked per key from
# a grid of the detectors that mark the class's start (REFINE_ALLOWED in the
# benchmark) by the gain in starts within 20 ms over the unrefined boundary,
# averaged per engine ("none" with no offset: left alone; a pair without a
# gain is absent and takes its class's model). reliability: the share of
# training starts the model placed within 20 ms (per engine, then averaged),
# which boundary_confidence weighs.
[boundary]
{body}
""")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write-calibration", action="store_true", help=f"store the fitted values in {DATA_FILE.name}")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--write-refinement", action="store_true",
                        help=f"store only the all-voice start correction and {refine.DATA_FILE.name} (the match test's values stay)")
    args = parser.parse_args(argv)
    from .harness import markdown_table

    lovo_rows, start_models, refine_models = leave_one_voice_out(args.quick)
    if args.write_refinement:
        print(markdown_table(lovo_rows))
        write_start_correction(start_models)
        write_refinement(refine_models)
        print(f"wrote the alignment start correction in {DATA_FILE} and {refine.DATA_FILE}")
        return 0
    rows, calibration = measure(args.quick)
    calibration["alignment"] = start_models
    print(markdown_table(rows + lovo_rows))
    print(calibration)
    if args.write_calibration:
        write_calibration(calibration)
        write_refinement(refine_models)
        print(f"wrote {DATA_FILE} and {refine.DATA_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
