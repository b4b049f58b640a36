"""Refit the speech calibration on TTS voices: ``python -m usdface.speech.calibrate``.

The voices of ALIGNMENT_VOICES speak the Harvard sentence lists of
FIT_LISTS; their engines' own phone times are the truth for the alignment
start correction, the boundary refinement and the boundary confidence. The flite voices of
FLITE_VOICES are also recognised without a transcript (the recognition start
correction and confidence), and the transcript match test is measured on
them, on espeak-ng, on long espeak-ng clips and on the pocketsphinx-testdata
recordings with wrong transcripts. :mod:`usdface.speech.calibration_fit`
fits the parameters; this module measures and rewrites ``data/alignment.toml``,
``data/refine.toml`` and ``data/confidence.toml`` (atomically). It takes some minutes.
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import fields
from datetime import UTC, datetime
from functools import cache
from pathlib import Path

import numpy as np

from ..errors import ConfigurationError, UsdFaceError
from ..fileio import atomic_write_text, remove_stale_temporaries
from ..track import PhonemeTrack
from . import calibration, calibration_fit, confidence, refine, synthesize
from . import text as text_module
from .align import align_phones, recognise_phones, score_gap, transcript_match_sums
from .audio import load_audio
from .calibration_fit import Clip, MatchTrial, Sums, Take
from .sphinx import Phone, recognize_phones

log = logging.getLogger(__name__)

SENTENCES_FILE = Path(__file__).resolve().parent / "data" / "harvard_sentences.toml"
FIT_LISTS = (1, 3, 5)
# Voices of the alignment start correction and the refinement.
ALIGNMENT_VOICES = (
    ("flite", "slt"), ("flite", "awb"), ("flite", "rms"), ("flite", "kal16"),
    ("espeak-ng", "en-us"), ("espeak-ng", "en-gb"), ("espeak-ng", "en-us+m3"), ("espeak-ng", "en-us+f2"),
    ("espeak-ng", "en-gb-x-rp+m1"), ("espeak-ng", "en-us-nyc+f4"),
)
# flite voices of the recognition start correction, the gap limit and the match test.
FLITE_VOICES = ("slt", "awb", "rms")
MATCH_ESPEAK_VOICE = "en-us"
# Long espeak-ng clips: sentences at these rates (words per minute) joined by pauses.
LONG_RATES_WPM = (165, 180, 150, 195)
LONG_PAUSE_S = 0.35
# Recorded speech with transcripts (Debian's pocketsphinx-testdata).
RECORDINGS = Path("/usr/share/pocketsphinx/test/data/librivox")


@cache
def harvard_lists(path: Path = SENTENCES_FILE) -> dict[int, tuple[str, ...]]:
    """The Harvard sentence lists of ``path`` by number."""
    with path.open("rb") as handle:
        data = tomllib.load(handle)
    return {int(entry["number"]): tuple(str(s) for s in entry["sentences"]) for entry in data["list"]}


def sentences(lists: Iterable[int]) -> list[str]:
    """The sentences of the Harvard ``lists``, in order."""
    return [s for number in lists for s in harvard_lists()[number]]


def align_take(engine: str, voice: str, sentence: str, wav: Path) -> tuple[PhonemeTrack, list[Phone] | None]:
    """Speak ``sentence`` into ``wav``: the engine's phone times and the raw forced alignment (None when none fits)."""
    truth = synthesize(sentence, wav, engine=engine, voice=voice)
    try:
        return truth, list(align_phones(load_audio(wav), text_module.words(sentence)).phones)
    except UsdFaceError:
        return truth, None


def _take(engine: str, voice: str, truth: PhonemeTrack, phones: Sequence[Phone], wav: Path) -> Take:
    """A take of the speech in ``wav``, with its refinement features."""
    audio = load_audio(wav)
    return Take(engine, voice, truth, tuple(phones), refine.features(audio.samples, audio.sample_rate))


def _sums(aligned: Sequence[Phone], recognised: Sequence[Phone]) -> Sums:
    return sum(p.score for p in aligned), sum(p.score for p in recognised), max(aligned[-1].end if aligned else 0, 1)


def decode_clip(engine: str, voice: str, sentence: str, wrong: str, wav: Path) -> Clip:
    """Speak ``sentence`` into ``wav``, align it with its own and the ``wrong`` transcript and recognise it."""
    truth = synthesize(sentence, wav, engine=engine, voice=voice)
    audio = load_audio(wav)
    found = align_phones(audio, text_module.words(sentence))
    reference = recognise_phones(audio)  # the match test's free recognition
    try:
        misaligned = list(align_phones(audio, text_module.words(wrong)).scored)
        gap_wrong, sums_wrong = score_gap(misaligned, reference), _sums(misaligned, reference)
    except UsdFaceError:  # a wrong transcript that does not align is as far from matching as it gets
        gap_wrong, sums_wrong = -np.inf, None
    recognised = recognize_phones(audio.pcm16())  # as usdface recognises without a transcript
    return Clip(score_gap(found.scored, reference), gap_wrong, _sums(list(found.scored), reference), sums_wrong,
                truth, tuple(found.phones), tuple(recognised))


def decode_clips(engine: str, voice: str, lines: Sequence[str], folder: Path) -> list[Clip]:
    """:func:`decode_clip` of each of ``lines``, the next line's transcript the wrong one."""
    folder.mkdir(parents=True, exist_ok=True)
    return [decode_clip(engine, voice, s, lines[(i + 1) % len(lines)], folder / f"{engine}-{voice}-{i}.wav")
            for i, s in enumerate(lines)]


def long_trials(lines: Sequence[str], folder: Path) -> list[MatchTrial]:
    """The match test on two long espeak-ng clips (each half of ``lines``), each with the other's transcript as the wrong one."""
    import soundfile

    halves = [lines[: len(lines) // 2], lines[len(lines) // 2:]]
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
    return [MatchTrial(np.nan, np.nan, transcript_match_sums(audio, transcript),
                       transcript_match_sums(audio, clips[1 - index][1])) for index, (audio, transcript) in enumerate(clips)]


def recording_trials(folder: Path = RECORDINGS) -> list[MatchTrial]:
    """The match test on the recordings of ``folder`` (a ``transcription`` listing), each with the next one's transcript as the wrong one."""
    listing = folder / "transcription"
    if not listing.is_file():
        raise ConfigurationError(f"no recordings with transcripts in {folder}: install pocketsphinx-testdata or give --recordings")
    items = []
    for line in listing.read_text().splitlines():
        body, _, name = line.replace("<s>", "").replace("</s>", "").rpartition("(")
        items.append((folder / f"{name.strip(') ')}.wav", body.strip()))
    trials = []
    for index, (path, transcript) in enumerate(items):
        audio = load_audio(path)
        recognised = recognise_phones(audio)
        aligned = list(align_phones(audio, transcript.split()).scored)
        try:
            misaligned = list(align_phones(audio, items[(index + 1) % len(items)][1].split()).scored)
            gap_wrong, sums_wrong = score_gap(misaligned, recognised), _sums(misaligned, recognised)
        except UsdFaceError:
            gap_wrong, sums_wrong = -np.inf, None
        trials.append(MatchTrial(score_gap(aligned, recognised), gap_wrong, _sums(aligned, recognised), sums_wrong))
    return trials


def measure_and_fit(folder: Path, recordings: Path = RECORDINGS
                    ) -> tuple[calibration.Calibration, dict[str, refine.BoundaryModel], confidence.ConfidenceModel]:
    """Speak, align and recognise the fitting sentences in ``folder``; the fitted calibration, refinement and confidence models."""
    lines = sentences(FIT_LISTS)
    takes = []
    for engine, voice in ALIGNMENT_VOICES:
        log.info("aligning %s %s", engine, voice)
        (folder / engine / voice).mkdir(parents=True, exist_ok=True)
        for index, sentence in enumerate(lines):
            wav = folder / engine / voice / f"{index}.wav"
            truth, phones = align_take(engine, voice, sentence, wav)
            if phones:
                takes.append(_take(engine, voice, truth, phones, wav))
    start_models = calibration_fit.fit_start_models(takes)
    log.info("fitting the refinement on %d takes", len(takes))
    refine_models = calibration_fit.fit_refinement(takes, start_models)
    confidence_model = calibration_fit.fit_confidence(takes, start_models, refine_models)
    log.info("measuring the match test")
    flite = [c for voice in FLITE_VOICES for c in decode_clips("flite", voice, lines, folder / "clips")]
    espeak = decode_clips("espeak-ng", MATCH_ESPEAK_VOICE, lines, folder / "clips")
    fitted = calibration_fit.fit_calibration(start_models, flite, espeak, long_trials(lines, folder / "long"),
                                             recording_trials(recordings))
    return fitted, refine_models, confidence_model


def _numbers(values: Sequence[int]) -> str:
    """``1, 3 and 5``."""
    text = [str(v) for v in values]
    return ", ".join(text[:-1]) + f" and {text[-1]}" if len(text) > 1 else "".join(text)


def _voices(engine: str) -> str:
    return ", ".join(v for e, v in ALIGNMENT_VOICES if e == engine)


def _start_table(models: Mapping[str, calibration.StartModel]) -> str:
    lines = []
    for name, model in models.items():
        values = {f.name: getattr(model, f.name) for f in fields(calibration.StartModel)}
        kept = {k: v for k, v in values.items() if v or k == "intercept"}
        lines.append(f"{name} = {{ " + ", ".join(f"{k} = {v:.5f}" for k, v in kept.items()) + " }")
    return "\n".join(lines)


def alignment_toml(fitted: calibration.Calibration, stamp: str) -> str:
    """The text of ``data/alignment.toml`` for ``fitted``, measured on ``stamp`` (a date)."""
    return f"""# Calibration of forced alignment and phone recognition (usdface.speech.calibration).
#
# Measured {stamp} with
#     python -m usdface.speech.calibrate
# on Harvard sentence lists {_numbers(FIT_LISTS)} (ground truth: the TTS engines' own phone
# times); benchmarks/bench_speech_accuracy.py reports the effect on the other
# lists, which the fit never saw.

# Per phone class, the model of seconds added to a phone's start as the
# aligner (alignment) or pocketsphinx (recognition) reports it (weights per
# frame; see usdface.speech.calibration):
# a least-squares fit of minus the start error for alignment, the median for
# recognition (flite {", ".join(FLITE_VOICES)}). The boundary between two
# phones moves with the second's start.
# The alignment models are fitted on all the voices of the leave-one-voice-out
# benchmark (stop and affricate starts on flite only: espeak-ng puts them at
# the release):
#     flite {_voices("flite")}
#     espeak-ng {_voices("espeak-ng")}
[alignment.start_correction]
{_start_table(fitted.start_models["alignment"])}

[recognition.start_correction]
{_start_table(fitted.start_models["recognition"])}

# Transcript match test (usdface.speech.align.match_score): the score gap per
# 10 ms frame (natural log) between the alignment's first pass and free
# recognition by the phone loop over the sampled frames, divided by recognition's own score per frame (magnitude) to
# recognition_scale_power: speech the acoustic model fits badly (espeak-ng)
# widens the gap of right transcripts too. With power 0 (the plain gap) right
# long espeak-ng pieces fall to the limit, with 0.5 and more wrong espeak-ng
# sentences pass it (benchmarks/bench_speech_accuracy.py). The limit is
# midway between the lowest right and the highest wrong score: flite and
# espeak-ng sentences each with the next one's transcript, two
# long espeak-ng clips of them joined by {LONG_PAUSE_S} s pauses each with the
# other's transcript, and the pocketsphinx-testdata librivox recordings with
# shifted transcripts.
[match]
recognition_scale_power = {fitted.recognition_scale_power}
min_match_score = {fitted.min_match_score:.2f}
# The mean score per 10 ms frame of the alignment's first pass minus that of
# free recognition by the phone loop (natural log), midway between the lowest right and the
# highest wrong gap of the flite sentences and the librivox recordings.
min_score_gap = {fitted.min_score_gap:.2f}
# Per-phone confidence: a logistic of the phone's own score gap, 0.5 at the
# limit, a quarter of the way to the typical right score per width.
confidence_centre = {fitted.confidence_centre:.2f}
confidence_width = {fitted.confidence_width:.2f}

# Confidence given to recognised phones: the fraction of the true phones that
# pocketsphinx's allphone recognition finds (flite sentences).
[recognition]
confidence = {fitted.recognition_confidence:.2f}
"""


def refine_toml(models: Mapping[str, refine.BoundaryModel], stamp: str) -> str:
    """The text of ``data/refine.toml`` for ``models``, measured on ``stamp`` (a date)."""
    lines = []
    for key, model in sorted(models.items(), key=lambda kv: (">" in kv[0], kv[0])):
        name = f'"{key}"' if ">" in key else key
        lines.append(f'{name} = {{ detector = "{model.detector}", search_ms = {model.search_s * 1000:g}, '
                     f"context_ms = {model.context_s * 1000:g}, penalty = {model.penalty:g}, offset_ms = {model.offset_s * 1000 + 0.0:g} }}")
    body = "\n".join(lines)
    return f"""# Acoustic refinement of aligned phone boundaries (usdface.speech.refine).
#
# Measured {stamp} with
#     python -m usdface.speech.calibrate
# on Harvard lists {_numbers(FIT_LISTS)} spoken by
#     flite {_voices("flite")}
#     espeak-ng {_voices("espeak-ng")}
# (truth: the engines' own phone times; stop and affricate starts from flite
# only, as espeak-ng puts them at the release), on top of the start
# correction in alignment.toml. The benchmark's leave-one-voice-out rows fit
# the same way without the voice they report.
#
# One model per boundary: "<previous class>><class>" where that pair had at
# least {calibration_fit.REFINE_MIN_PAIR} training boundaries, else "<class>" of the phone that starts
# there. detector: the change looked for; search_ms: how far from the
# aligner's boundary; context_ms: the length averaged either side; penalty:
# dB one 10 ms of movement costs; offset_ms: added after. Picked per key from
# a grid of the detectors that mark the class's start (REFINE_ALLOWED in
# usdface.speech.calibration_fit) by the gain in starts within 20 ms over the
# unrefined boundary, averaged per engine ("none" with no offset: left alone; a pair without a
# gain is absent and takes its class's model).
[boundary]
{body}
"""


def confidence_toml(model: confidence.ConfidenceModel, stamp: str) -> str:
    """The text of ``data/confidence.toml`` for ``model``, measured on ``stamp`` (a date)."""
    weights = "\n".join(f'"{name}" = {model.weights[name]:.6g}' for name in confidence.feature_names() if name in model.weights)
    return f"""# Boundary confidence (usdface.speech.confidence): the probability that an
# aligned phone's start is within 20 ms of where it was said.
#
# Measured {stamp} with
#     python -m usdface.speech.calibrate
# on Harvard lists {_numbers(FIT_LISTS)} spoken by
#     flite {_voices("flite")}
#     espeak-ng {_voices("espeak-ng")}
# (truth: the engines' own phone times, every start, stops included), aligned
# and then corrected and refined with alignment.toml and refine.toml.
# benchmarks/bench_speech_accuracy.py fits it the same way without the voice
# it reports (leave one voice out) and measures it on lists 2 and 4.
#
# A logistic regression (calibration_fit.fit_confidence: Newton's method,
# L2 penalty {calibration_fit.CONFIDENCE_L2:g} on standardised inputs) of "within 20 ms" on the
# measures of usdface.speech.refine.boundary_measures (ms, dB, ln of
# duration / 80 ms) and indicators of the classes of the phones either side
# and of their pair (a pair with fewer than {calibration_fit.CONFIDENCE_MIN_PAIR} fitting starts has none).
# The weights are for the inputs as they are (not standardised); an input
# absent weighs 0. flag_below: the confidence under which a start is flagged
# for review, the {calibration_fit.FLAG_SHARE:.0%} quantile of the fitting starts' confidences.
[model]
intercept = {model.intercept:.6g}
flag_below = {model.flag_below:.4f}

[model.weights]
{weights}
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m usdface.speech.calibrate", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=calibration.DATA_FILE.parent,
                        help="folder to write alignment.toml, refine.toml and confidence.toml into (default: the package's data)")
    parser.add_argument("--recordings", type=Path, default=RECORDINGS, help=f"recordings with transcripts (default: {RECORDINGS})")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        with tempfile.TemporaryDirectory(prefix="usdface-calibrate-") as scratch:
            fitted, refinement, boundary_confidence = measure_and_fit(Path(scratch), args.recordings)
        stamp = datetime.now(UTC).strftime("%Y-%m-%d")
        remove_stale_temporaries(args.out)
        atomic_write_text(args.out / calibration.DATA_FILE.name, alignment_toml(fitted, stamp))
        atomic_write_text(args.out / refine.DATA_FILE.name, refine_toml(refinement, stamp))
        atomic_write_text(args.out / confidence.DATA_FILE.name, confidence_toml(boundary_confidence, stamp))
    except UsdFaceError as error:
        log.error("%s", error)
        return error.exit_code
    log.info("wrote %s, %s and %s in %s", calibration.DATA_FILE.name, refine.DATA_FILE.name, confidence.DATA_FILE.name, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
