"""Speech front end accuracy: pocketsphinx alignment boundaries vs flite/espeak ground truth, raw and bias-corrected; allphone phone error rate; transcript-match score gaps.

Ground truth is the TTS engines' own phone timing. The per-class start
corrections and the match threshold are fitted on one half of the sentences
(Harvard lists 1, 3, 5) and reported on the other (lists 2, 4), so the
"corrected" numbers are held out. Run with ``--write-calibration`` to store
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
from usdface.speech.align import score_gap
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


def _decode(engine: str, voice: str, sentence: str, wrong: str, folder: Path) -> Clip:
    path = folder / f"{engine}-{voice}-{abs(hash(sentence))}.wav"
    truth = synthesize(sentence, path, engine=engine, voice=voice)
    pcm = load_audio(path).pcm16()
    words = text_module.words(sentence)
    ensure_pronunciations(words + text_module.words(wrong))
    aligned = align_phones(pcm, words)
    recognised = recognize_phones(pcm)
    try:
        gap_wrong = score_gap(align_phones(pcm, text_module.words(wrong)), recognised)
    except Exception:  # noqa: BLE001 - a failed wrong alignment is as far from matching as it gets
        gap_wrong = -np.inf
    return Clip(voice, sentence, truth, aligned, recognised, score_gap(aligned, recognised), gap_wrong)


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


def _human_gaps() -> tuple[list[float], list[float]]:
    """Score gaps of the pocketsphinx-testdata librivox recordings, right and shifted transcripts."""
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
        right.append(score_gap(align_phones(pcm, transcript.split()), recognised))
        try:
            wrong.append(score_gap(align_phones(pcm, other.split()), recognised))
        except Exception:  # noqa: BLE001
            wrong.append(-np.inf)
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

    right = [c.gap_right for c in train_clips]
    wrong = [c.gap_wrong for c in train_clips]
    human_right, human_wrong = _human_gaps() if not quick else ([], [])
    right_all, wrong_all = right + human_right, [w for w in wrong + human_wrong if np.isfinite(w)]
    threshold = round((min(right_all) + max(wrong_all)) / 2, 1) if wrong_all else round(min(right_all) - 10, 1)
    typical = float(np.median(right_all))
    held_right = [c.gap_right for g in test_clips.values() for c in g]
    held_wrong = [c.gap_wrong for g in test_clips.values() for c in g]
    rows.append(Row(
        "speech_accuracy", "transcript match test (score gap per frame)",
        metrics={"right_min": min(right_all), "right_median": typical, "wrong_max": max(wrong_all) if wrong_all else float("nan"),
                 "threshold": threshold,
                 "held_out_right_accepted_pct": 100 * float(np.mean([g >= threshold for g in held_right])),
                 "held_out_wrong_rejected_pct": 100 * float(np.mean([g < threshold for g in held_wrong]))},
        note="flite training sentences plus the pocketsphinx-testdata librivox recordings fit the threshold",
    ))
    recognition_accuracy = float(np.mean([_phone_error_rate(c.truth, c.recognised)[1] for c in train_clips]))
    calibration = {
        "alignment": alignment_table,
        "recognition": recognition_table,
        "min_score_gap": threshold,
        "confidence_centre": threshold,
        "confidence_width": round(max(1.0, (typical - threshold) / 4), 1),
        "recognition_confidence": round(recognition_accuracy, 2),
    }
    return rows, calibration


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

# Transcript match test: the mean acoustic score per 10 ms frame of the
# forced alignment minus that of free phone recognition over the same audio
# (pocketsphinx log units). Right transcripts score a little below free
# recognition, wrong ones far below; the limit is midway between the lowest
# right and the highest wrong score (flite sentences and the
# pocketsphinx-testdata librivox recordings with shifted transcripts).
[match]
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
