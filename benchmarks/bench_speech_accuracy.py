"""Speech front end accuracy: forced-alignment boundaries vs flite/espeak ground truth, raw and bias-corrected, per held-out voice; allphone phone error rate; transcript-match scores.

Ground truth is the TTS engines' own phone timing. The per-class start
corrections and the match threshold are fitted
(:mod:`usdface.speech.calibration_fit`, on speech measured as
:mod:`usdface.speech.calibrate` measures it) on one half of the sentences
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
the boundary confidence (:mod:`usdface.speech.confidence`, fitted on the
other voices' lists 1, 3, 5 like the rest, its threshold flagging 12 % of
their starts) flags the held-out starts off by 20 ms or more: AUC, the share
flagged and how much likelier a flagged start is off than an unflagged one
(per voice, their mean, and over all held-out starts pooled). The own-voice rows fit
the same parameters on the reported voice's own lists 1, 3, 5, stops
included: what this calibration reaches when it knows the voice it is measured on.
Those takes (audio, truth, raw alignment) are cached under
``benchmarks/.cache/speech_accuracy/``.

The shipped calibration (``usdface/speech/data/alignment.toml`` and
``refine.toml``, fitted on every voice) is written by
``python -m usdface.speech.calibrate``, not by this benchmark.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import tempfile
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from usdface import phonemes
from usdface.errors import ConfigurationError
from usdface.speech import (
    acoustic_model,
    adaptation,
    calibrate,
    confidence,
    lip_closures,
    refine,
    rendering,
    sphinx,
    viterbi,
)
from usdface.speech import calibration_fit as fitting
from usdface.speech import features as front_end
from usdface.speech.align import align_phones
from usdface.speech.audio import load_audio
from usdface.speech.calibration import DATA_FILE, StartModel, corrected_times
from usdface.speech.calibration_fit import STOP_CLASSES, MatchTrial, Sums
from usdface.track import PhonemeSegment, PhonemeTrack

from .harness import Row

TEST_LISTS = (2, 4)
TRAIN = calibrate.sentences(calibrate.FIT_LISTS)
TEST = calibrate.sentences(TEST_LISTS)
FLITE_VOICES = calibrate.FLITE_VOICES
CLASSES = fitting.CLASSES
# The match test's row reports how well each of SCALE_POWERS separates right
# from wrong on the training set (the fit uses calibration_fit.MATCH_POWER).
SCALE_POWERS = (0.0, 0.25, 0.5, 0.75, 1.0)


def _errors(truth: PhonemeTrack, phones: tuple[sphinx.Phone, ...], models: dict[str, StartModel]) -> list[tuple[str, float]]:
    """(class, corrected start - true start) of every phone matched by name (``models={}``: the raw decoder times)."""
    times = corrected_times(phones, "alignment", models=models)
    return [(phonemes.phoneme_class(phones[i].phoneme).value, times[i][0] - true_start)
            for i, true_start in fitting.matched_starts([p.phoneme for p in phones], truth)]


def _stats(errors: list[float]) -> dict[str, float]:
    values = np.abs(np.array(errors)) if errors else np.array([np.nan])
    return {
        "mae_ms": float(values.mean() * 1000),
        "within20_pct": float((values < 0.02).mean() * 100),
        "within50_pct": float((values < 0.05).mean() * 100),
        "bias_ms": float(np.median(errors) * 1000) if errors else float("nan"),
        "n": float(len(errors)),
    }


def _recordings(quick: bool) -> list[MatchTrial]:
    """The match test on the pocketsphinx-testdata recordings (none when quick or not installed)."""
    if quick:
        return []
    try:
        return calibrate.recording_trials()
    except ConfigurationError:
        return []


def measure(quick: bool) -> list[Row]:
    """The rows of the start correction and match test fitted on the training sentences, reported on the others."""
    train = TRAIN[:6] if quick else TRAIN
    test = TEST[:6] if quick else TEST
    voices = FLITE_VOICES[:1] if quick else FLITE_VOICES
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="usdface-bench-") as scratch:
        folder = Path(scratch)
        train_clips = [c for v in voices for c in calibrate.decode_clips("flite", v, train, folder / "train")]
        test_clips = {v: calibrate.decode_clips("flite", v, test, folder / "test") for v in voices}
        espeak_clips = calibrate.decode_clips("espeak-ng", calibrate.MATCH_ESPEAK_VOICE, test, folder / "test")
        espeak_train = calibrate.decode_clips("espeak-ng", calibrate.MATCH_ESPEAK_VOICE, train, folder / "train")
        long_train = calibrate.long_trials(train, folder / "train")
        long_test = calibrate.long_trials(test, folder / "test")
    alignment_table = fitting.class_start_models(
        e for c in train_clips for e in fitting.start_errors(c.aligned, fitting.matched_starts([p.phoneme for p in c.aligned], c.truth)))

    pooled: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for label, group in [*((f"flite {v}", c) for v, c in test_clips.items()), ("espeak-ng en-us", espeak_clips)]:
        raw = [e for c in group for _, e in _errors(c.truth, c.aligned, {})]
        fixed = [e for c in group for _, e in _errors(c.truth, c.aligned, alignment_table)]
        before, after = _stats(raw), _stats(fixed)
        rates = [fitting.phone_error_rate(c.truth, c.recognised) for c in group]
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
                for phone_class, error in _errors(clip.truth, clip.aligned, {}):
                    pooled[phone_class]["raw"].append(error)
                for phone_class, error in _errors(clip.truth, clip.aligned, alignment_table):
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

    # The match test: scaled score gaps of flite, espeak-ng (short and long) and human speech.
    trials: list[MatchTrial] = [*train_clips, *espeak_train, *long_train, *_recordings(quick)]
    sums_right, sums_wrong = [t.sums_right for t in trials], [t.sums_wrong for t in trials]
    power = fitting.MATCH_POWER
    limit = fitting.match_limit(sums_right, sums_wrong, power)
    right_scores = fitting.match_scores(sums_right, power)
    wrong_scores = [w for w in fitting.match_scores(sums_wrong, power) if np.isfinite(w)]
    held: dict[str, list[MatchTrial]] = {"flite": [c for g in test_clips.values() for c in g], "espeak": [*espeak_clips],
                                         "long_espeak": long_test}
    metrics = {"power": power, "right_min": min(right_scores), "right_median": float(np.median(right_scores)),
               "wrong_max": max(wrong_scores) if wrong_scores else float("nan"), "threshold": limit}
    metrics.update({f"wrong_max/right_min_p{p:g}": _separation(sums_right, sums_wrong, p) for p in SCALE_POWERS})
    for name, scored in [("held_out", [t for g in held.values() for t in g]), *held.items()]:
        right = fitting.match_scores([t.sums_right for t in scored], power)
        wrong = fitting.match_scores([t.sums_wrong for t in scored], power)
        metrics[f"{name}_right_accepted_pct"] = 100 * float(np.mean([r >= limit for r in right]))
        metrics[f"{name}_wrong_rejected_pct"] = 100 * float(np.mean([w < limit for w in wrong]))
    rows.append(Row(
        "speech_accuracy", "transcript match test (scaled score gap to free recognition)",
        metrics=metrics,
        note="fitted on flite and espeak-ng training sentences, two long espeak-ng clips of them and the "
             "pocketsphinx-testdata librivox recordings; held out: lists 2 and 4 short and as two long espeak-ng clips",
    ))
    return rows


def _separation(right: list[Sums], wrong: list[Sums], power: float) -> float:
    """How far apart right and wrong scores lie: the highest wrong one over the lowest right one (> 1 when they part)."""
    right_scores, wrong_scores = fitting.match_scores(right, power), [w for w in fitting.match_scores(wrong, power) if np.isfinite(w)]
    return max(wrong_scores) / min(right_scores) if wrong_scores and min(right_scores) < 0 else float("inf")


# ---------------------------------------------------------------------------
# Leave one voice out: every calibrated parameter is fitted on all the voices
# but one (their lists 1, 3, 5) and measured on the one left out (lists 2, 4).

CACHE = Path(__file__).resolve().parent / ".cache" / "speech_accuracy"
LOVO_VOICES = calibrate.ALIGNMENT_VOICES
QUICK_VOICES = (("flite", "slt"), ("flite", "awb"), ("espeak-ng", "en-us"))


@dataclass(frozen=True, eq=False)
class Take(fitting.Take):
    """A fitting take with its sentence, its half of the lists and its audio."""

    sentence: str
    train: bool
    wav: Path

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
        truth, phones = calibrate.align_take(engine, voice, sentence, wav)
        data = {"truth": truth.to_json(None), "phones": [asdict(p) for p in phones] if phones else None}
        meta.write_text(json.dumps(data))
    if not data["phones"]:
        return None
    audio = load_audio(wav)
    truth, levels = PhonemeTrack.from_json(data["truth"]), lip_closures.hop_levels(audio.samples, audio.sample_rate)
    return Take(engine, voice, truth, tuple(sphinx.Phone(**p) for p in data["phones"]),
                refine.features(audio.samples, audio.sample_rate), sentence, train, wav, levels=levels,
                lips=fitting.lip_truth(truth, engine, levels, audio.sample_rate), sample_rate=audio.sample_rate)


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


def _start_errors(takes: list[Take], segments: dict[int, list[PhonemeSegment]], lips: bool) -> tuple[np.ndarray, list[str]]:
    """|ours - true start| of every matched start, and its class, against the lips' truth or the engine's own times."""
    errors, classes = [], []
    for take in takes:
        ours = segments[id(take)]
        for index, true_start in fitting.matched_starts([s.phoneme for s in ours], take.lip_track if lips else take.truth):
            errors.append(abs(ours[index].start - true_start))
            classes.append(phonemes.phoneme_class(ours[index].phoneme).value)
    return np.array(errors), classes


def _summary(takes: list[Take], segments: dict[int, list[PhonemeSegment]]) -> dict[str, float]:
    """Within 20 / 50 ms (all matched starts, and those not of stops) and closed recall and precision at 100 fps, against
    the lips' truth (espeak-ng stops from their closure's silence; ``*_engine_pct``: the engine's own phone times)."""
    error, classes = _start_errors(takes, segments, lips=True)
    engine_error, _ = _start_errors(takes, segments, lips=False)
    other = error[[c not in STOP_CLASSES for c in classes]]
    recall, precision = fitting.closed_scores((t.lip_track, segments[id(t)]) for t in takes)
    engine_recall, engine_precision = fitting.closed_scores((t.truth, segments[id(t)]) for t in takes)
    return {"within20_pct": float((error < 0.02).mean() * 100), "within50_pct": float((error < 0.05).mean() * 100),
            "nonstop_within20_pct": float((other < 0.02).mean() * 100),
            "closed_recall_pct": recall, "closed_precision_pct": precision,
            "within20_engine_pct": float((engine_error < 0.02).mean() * 100),
            "within50_engine_pct": float((engine_error < 0.05).mean() * 100),
            "closed_recall_engine_pct": engine_recall, "closed_precision_engine_pct": engine_precision,
            "boundaries": float(error.size)}


def _refined(take: Take, start_models: dict, models: dict,
             scorer: confidence.ConfidenceModel | None = None) -> list[PhonemeSegment]:
    samples, rate = take.samples()
    return refine.refine_segments(samples, rate, fitting.corrected_segments(take.phones, start_models), models, scorer)


def _scored_starts(takes: list[Take], segments: dict[int, list[PhonemeSegment]]) -> tuple[np.ndarray, np.ndarray]:
    """The confidence of every matched start and whether it is off by 20 ms or more."""
    values, missed = [], []
    for take in takes:
        ours = segments[id(take)]
        for index, true_start in fitting.matched_starts([s.phoneme for s in ours], take.truth):
            values.append(ours[index].confidence)
            missed.append(abs(ours[index].start - true_start) >= 0.02)
    return np.array(values, dtype=np.float64), np.array(missed, dtype=bool)


def _flag_metrics(values: np.ndarray, missed: np.ndarray, flagged: np.ndarray) -> dict[str, float]:
    """How well the confidence ``values`` rank, and ``flagged`` picks out, the starts ``missed`` by 20 ms or more."""
    # the chance that a missed start has lower confidence than a hit one (ties count half)
    low, high = values[missed], values[~missed]
    auc = float((low[:, None] < high[None, :]).mean() + 0.5 * (low[:, None] == high[None, :]).mean()) if low.size and high.size else float("nan")

    def rate(mask: np.ndarray) -> float:
        return float(missed[mask].mean() * 100) if mask.any() else float("nan")

    when, otherwise = rate(flagged), rate(~flagged)
    return {"flag_auc": auc, "flagged_pct": float(flagged.mean() * 100), "missed_when_flagged_pct": when,
            "missed_when_not_flagged_pct": otherwise, "flag_ratio": when / otherwise if otherwise else float("inf")}


def _pipeline_track(take: Take) -> PhonemeTrack:
    """:func:`usdface.speech.align.align_audio` of the take, cached while the speech modules and calibration stay the same."""
    import importlib

    align, calibration, chunking = (importlib.import_module(f"usdface.speech.{m}") for m in ("align", "calibration", "chunking"))
    key = _source_key(align, sphinx, chunking, calibration, refine, confidence, lip_closures, rendering)
    data = b"|".join(f.read_bytes() for f in (DATA_FILE, refine.DATA_FILE, confidence.DATA_FILE, lip_closures.DATA_FILE))
    key = hashlib.sha1(f"{key}|{data!r}|{take.wav.name}".encode()).hexdigest()[:16]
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
        segments = {id(t): list(_pipeline_track(t).segments) for t in test}
        summary = _summary(test, segments)
        metrics = {f"align_audio_{k}": v for k, v in summary.items() if k != "boundaries"}
        values, missed = _scored_starts(test, segments)
        metrics.update({f"align_audio_{k}": v for k, v in _flag_metrics(values, missed, values < confidence.FLAG_BELOW).items()})
        rows.append(Row("speech_accuracy", f"align_audio, {speaker} ({len(test)} sentences)", metrics=metrics,
                        note="shipped calibration, refinement and confidence (segment.confidence, flagged under "
                             "FLAG_BELOW); voices seen in fitting, sentences not"))
    return rows


def own_voice_rows(takes: list[Take]) -> list[Row]:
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
        start_models = fitting.fit_start_models(fit, engines)
        refine_models = fitting.fit_refinement(fit, start_models, engines)
        summary = _summary(test, {id(t): _refined(t, start_models, refine_models) for t in test})
        rows.append(Row("speech_accuracy", f"own-voice fit {speaker} ({len(test)} sentences)",
                        metrics={k: v for k, v in summary.items() if k != "boundaries"},
                        note="start correction and refinement fitted on this voice's lists 1, 3, 5 (stops included): "
                             "what the calibration reaches knowing the voice"))
    means = {k: float(np.mean([r.metrics[k] for r in rows])) for k in rows[0].metrics} if rows else {}
    rows.append(Row("speech_accuracy", f"own-voice fit, mean of {len(rows)}", metrics=means,
                    note="mean over the own-voice fit rows; goal for held-out voices >= 90 / 97 % within 20 / 50 ms"))
    return rows


def shipped_closures_row(takes: list[Take]) -> Row:
    """The English lip closures fitted on every voice's lists 1, 3, 5 (what ``data/lip_closures.toml``'s ``[english]`` holds)."""
    fit = [t for t in takes if t.train]
    start_models = fitting.fit_start_models(fit)
    refine_models = fitting.fit_refinement(fit, start_models)
    below_db, share, shifts = fitting.fit_english_closures(fit, {id(t): _refined(t, start_models, refine_models) for t in fit})
    metrics = {"closure_below_db": below_db if below_db is not None else float("nan"), "release_share": share,
               **{f"release_ms_{kind}_{context}": value * 1000 for (kind, context), value in shifts.items()}}
    return Row("speech_accuracy", f"English lip closures fitted on all {len({t.speaker for t in fit})} voices", metrics=metrics,
               note="the fit usdface/speech/data/lip_closures.toml's [english] holds: silence threshold (dB under the "
                    "loudest hops), the share of closures ending no earlier than the truth, and bilabial end shifts "
                    "(ms) per closure class and context")


def leave_one_voice_out(quick: bool) -> list[Row]:
    """The per held-out voice rows, the own-voice rows and the shipped pipeline's rows."""
    takes, failed = _takes(quick)
    rows = []
    pooled: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    speakers = list(dict.fromkeys(t.speaker for t in takes))
    for speaker in speakers:
        fit = [t for t in takes if t.speaker != speaker and t.train]
        test = [t for t in takes if t.speaker == speaker and not t.train]
        start_models = fitting.fit_start_models(fit)
        refine_models = fitting.fit_refinement(fit, start_models)
        scorer = fitting.fit_confidence(fit, start_models, refine_models)
        before = fitting.fit_start_models([t for t in fit if t.engine == "flite" and t.voice in FLITE_VOICES])
        columns = {
            "raw": {id(t): fitting.corrected_segments(t.phones, {}) for t in test},
            "before": {id(t): fitting.corrected_segments(t.phones, before) for t in test},
            "refit": {id(t): fitting.corrected_segments(t.phones, start_models) for t in test},
            "refined": {id(t): _refined(t, start_models, refine_models, scorer) for t in test},
        }
        below_db, share, shifts = fitting.fit_english_closures(fit, {id(t): _refined(t, start_models, refine_models) for t in fit})
        columns["closures"] = {id(t): lip_closures.english_closures(columns["refined"][id(t)], t.levels, t.sample_rate,
                                                                     below_db, shifts) for t in test}
        metrics = {}
        for name, segments in columns.items():
            summary = _summary(test, segments)
            metrics.update({f"{name}_{k}": v for k, v in summary.items() if k != "boundaries"})
        metrics["boundaries"] = summary["boundaries"]
        metrics["closure_below_db"] = below_db if below_db is not None else float("nan")
        metrics["release_share"] = share
        metrics.update({f"release_ms_{kind}_{context}": value * 1000 for (kind, context), value in shifts.items()})
        values, missed = _scored_starts(test, columns["refined"])
        metrics.update({**_flag_metrics(values, missed, values < scorer.flag_below), "flag_below": scorer.flag_below})
        pooled.append((values, missed, values < scorer.flag_below))
        rows.append(Row(
            "speech_accuracy", f"held-out voice {speaker} ({len(test)} sentences)", metrics=metrics,
            ratios={"refined/raw within20": metrics["refined_within20_pct"] / metrics["raw_within20_pct"]},
            note="fitted without this voice; raw = decoder, before = linear start model on flite slt, awb, rms (the "
                 "previous calibration), refit = linear start model on the other voices, refined = refit + acoustic "
                 "refinement, closures = refined + English lip closures (a bilabial stop from its closure's silence, "
                 "closure_below_db; end shifts release_ms_* reaching release_share of the ends; fitted on the other voices); closed_* against the lips' "
                 "truth (espeak-ng stops from their closure's silence), closed_*_engine_* against the engine's phone "
                 "times; flag_* = boundary confidence (fitted on the other voices) under its flag_below: "
                 "AUC, share flagged, % off by >= 20 ms when flagged / not, their ratio; goal >= 90 / 97 % within "
                 "20 / 50 ms, >= 90 % closed recall; restated goals: non-stop starts >= 90 % within 20 ms, all >= 97 % "
                 "within 50 ms, closed recall >= 92 %, precision >= 85 %; confidence goal AUC >= 0.75, ratio >= 3, <= 15 % flagged",
        ))
    keys = dict.fromkeys(k for r in rows for k in r.metrics if k != "boundaries")
    means = {k: float(np.nanmean([r.metrics.get(k, np.nan) for r in rows])) for k in keys}
    rows.append(Row("speech_accuracy", f"held-out voices, mean of {len(rows)}", metrics={**means, "unaligned_takes": float(failed)},
                    note="mean over the held-out voice rows"))
    values, missed, flagged = (np.concatenate(parts) for parts in zip(*pooled))
    rows.append(Row("speech_accuracy", f"boundary confidence, held-out voices pooled ({int(missed.size)} starts)",
                    metrics=_flag_metrics(values, missed, flagged),
                    note="every held-out start together, each scored and flagged by the fit without its voice; "
                         "goal AUC >= 0.75, ratio >= 3, <= 15 % flagged"))
    rows.append(shipped_closures_row(takes))
    rows += own_voice_rows(takes)
    rows += pipeline_rows(takes)
    return rows


def run(quick: bool) -> list[Row]:
    return measure(quick) + leave_one_voice_out(quick)
