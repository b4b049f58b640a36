"""Speech front end accuracy: pocketsphinx alignment boundaries vs flite/espeak ground truth, raw and bias-corrected; allphone phone error rate; transcript-match scores.

Ground truth is the TTS engines' own phone timing. The per-class start
corrections and the match threshold are fitted on one half of the sentences
(Harvard lists 1, 3, 5) and reported on the other (lists 2, 4), so the
"corrected" numbers are held out. The match threshold also sees espeak-ng
speech: the sentences one by one and joined by short pauses into long clips
(sampled by the match test as :func:`usdface.speech.align.align_audio` does). Run with ``--write-calibration`` to store
the fitted values in ``usdface/speech/data/alignment.toml``:

    .venv/bin/python -m benchmarks.bench_speech_accuracy --write-calibration
"""

from __future__ import annotations

import argparse
import difflib
import sys
import tempfile
from collections import defaultdict
from dataclasses import dataclass, fields
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from usdface import phonemes
from usdface.speech import synthesize
from usdface.speech import text as text_module
from usdface.speech.align import scaled_gap, score_gap, transcript_match_sums
from usdface.speech.audio import load_audio
from usdface.speech.calibration import DATA_FILE, StartModel, corrected_times
from usdface.speech.sphinx import align_phones, ensure_pronunciations, recognize_phones
from usdface.track import SILENCE, PhonemeTrack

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
    pcm = load_audio(path).pcm16()
    words = text_module.words(sentence)
    ensure_pronunciations(words + text_module.words(wrong))
    aligned = align_phones(pcm, words)
    recognised = recognize_phones(pcm)
    try:
        misaligned = align_phones(pcm, text_module.words(wrong))
        gap_wrong, sums_wrong = score_gap(misaligned, recognised), _sums(misaligned, recognised)
    except Exception:  # noqa: BLE001 - a failed wrong alignment is as far from matching as it gets
        gap_wrong, sums_wrong = -np.inf, None
    return Clip(voice, sentence, truth, aligned, recognised, score_gap(aligned, recognised), gap_wrong,
                _sums(aligned, recognised), sums_wrong)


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
    models = {}
    for phone_class in CLASSES:
        rows = samples.get(phone_class, [])
        if len(rows) < 5:
            models[phone_class] = StartModel()
            continue
        target = -np.array([e for _, e in rows])
        if mode == "recognition" or len(rows) < 30:
            models[phone_class] = StartModel(round(float(np.median(target)), 4))
            continue
        design = np.array([(1.0, *f) for f, _ in rows])
        weights = np.linalg.lstsq(design, target, rcond=None)[0]
        keep = np.abs(design @ weights - target) < 0.05
        weights = np.linalg.lstsq(design[keep], target[keep], rcond=None)[0]
        models[phone_class] = StartModel(*(round(float(w), 5) for w in weights))
    return models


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
        pcm = load_audio(path).pcm16()
        recognised = recognize_phones(pcm)
        other = items[(index + 1) % len(items)][1]
        ensure_pronunciations(transcript.split() + other.split())
        aligned = align_phones(pcm, transcript.split())
        right.append((score_gap(aligned, recognised), _sums(aligned, recognised)))
        try:
            misaligned = align_phones(pcm, other.split())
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
    threshold = round((min(right_all) + max(wrong_all)) / 2, 1) if wrong_all else round(min(right_all) - 10, 1)
    typical = float(np.median(right_all))
    # The match test: scaled score gaps of flite, espeak-ng (short and long) and human speech.
    sums_right = [c.sums_right for c in train_clips + espeak_train] + long_train_right + [m for _, m in human_right]
    sums_wrong = [c.sums_wrong for c in train_clips + espeak_train] + long_train_wrong + [m for _, m in human_wrong]
    power = MATCH_POWER
    right_scores, wrong_scores = _scores(sums_right, power), [w for w in _scores(sums_wrong, power) if np.isfinite(w)]
    limit = round((min(right_scores) + max(wrong_scores)) / 2, 1) if wrong_scores else round(min(right_scores) * 2, 1)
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
        "confidence_width": round(max(1.0, (typical - threshold) / 4), 1),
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


def run(quick: bool) -> list[Row]:
    return measure(quick)[0]


def write_calibration(calibration: dict, path: Path = DATA_FILE) -> None:
    """Store fitted values in the calibration data file, with how they were measured."""
    from usdface.fileio import atomic_write_text

    def table(models: dict[str, StartModel]) -> str:
        lines = []
        for name, model in models.items():
            values = {f.name: getattr(model, f.name) for f in fields(StartModel)}
            kept = {k: v for k, v in values.items() if v or k == "intercept"}
            lines.append(f"{name} = {{ " + ", ".join(f"{k} = {v:.5f}" for k, v in kept.items()) + " }")
        return "\n".join(lines)

    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d")
    atomic_write_text(path, f"""# Calibration of the pocketsphinx front end (usdface.speech.calibration).
#
# Measured {stamp} with
#     .venv/bin/python -m benchmarks.bench_speech_accuracy --write-calibration
# on flite voices {", ".join(FLITE_VOICES)} speaking Harvard sentence lists 1, 3 and 5
# (ground truth: flite's own phone times); the benchmark reports the effect on
# lists 2 and 4, which the fit never saw.

# Per phone class, the model of seconds added to a phone's start as
# pocketsphinx reports it (weights per frame; see usdface.speech.calibration):
# a least-squares fit of minus the start error for alignment, the median for
# recognition. The boundary between two phones moves with the second's start.
[alignment.start_correction]
{table(calibration["alignment"])}

[recognition.start_correction]
{table(calibration["recognition"])}

# Transcript match test (usdface.speech.align.match_score): the score gap per
# 10 ms frame between the forced alignment and free phone recognition over the
# sampled frames, divided by recognition's own score per frame (magnitude) to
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
min_match_score = {calibration["min_match_score"]:.1f}
# The mean score per 10 ms frame of the alignment minus that of free
# recognition (pocketsphinx log units), midway between the lowest right and the
# highest wrong gap of the flite sentences and the librivox recordings.
min_score_gap = {calibration["min_score_gap"]:.1f}
# Per-phone confidence: a logistic of the phone's own score gap, 0.5 at the
# limit, a quarter of the way to the typical right score per width.
confidence_centre = {calibration["confidence_centre"]:.1f}
confidence_width = {calibration["confidence_width"]:.1f}

# Confidence given to recognised phones: the fraction of the true phones that
# allphone recognition finds (training sentences).
[recognition]
confidence = {calibration["recognition_confidence"]:.2f}
""")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write-calibration", action="store_true", help=f"store the fitted values in {DATA_FILE.name}")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    rows, calibration = measure(args.quick)
    from .harness import markdown_table

    print(markdown_table(rows))
    print(calibration)
    if args.write_calibration:
        write_calibration(calibration)
        print(f"wrote {DATA_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
