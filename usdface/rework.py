"""Working a shot's words again: one word aligned or spoken anew, or the whole track derived with other options.

:func:`retype_word` corrects one word (its text, or how it is said) and
touches nothing outside the word's stretch (from the previous word's end to
the next word's start, :meth:`~usdface.usd.edits.ShotEditor.word_stretch`):

- recorded dialogue: the audio of the stretch and of the words either side
  of it (with :data:`CONTEXT_S` more) is aligned again with the new words
  between those two (a pronunciation given is a one-word lexicon, so the
  aligner uses it), and only the new words' phones are kept, cut to the
  stretch;
- a line espeak-ng spoke: the new words are spoken again in the same voice,
  fitted to the stretch's length (espeak-ng's rate, then padded or trimmed
  to the sample), and spliced into the line's audio, written as a new file
  of the shot folder (``edits-<hash>.wav``, named by its content, so an
  undone edit's audio is still there) that the edits layer makes the
  track's audio; the generated ``dialogue.wav`` is left as it is, so
  speaking the line again keeps the edit. Once the edit is saved,
  :meth:`ShotEditor.save <usdface.usd.edits.ShotEditor.save>` points ``/Shot/Audio`` at it.

Either way the stretch's phones go to
:meth:`~usdface.usd.edits.ShotEditor.replace_word` (unsaved until the
editor's ``save``). :func:`rederive` makes ``track.usda`` again from the
stored phones with other options and keeps the person's edits.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, get_args

import numpy as np

from .errors import EditError, UsdFaceError
from .track import SILENCE, PhonemeSegment, PhonemeTrack, Source

if TYPE_CHECKING:
    from .expressions import ExpressionKey
    from .speech.audio import Audio
    from .speech.lexicon import Lexicon
    from .usd.edits import ShotEditor, WordReplacement
    from .usd.shot import ShotPaths
    from .usd.track_prims import ComposedTrack, Orphan, TrackInfo
    from .visemes.markers import VisemeMarker

log = logging.getLogger(__name__)

#: Audio either side of a word's stretch that the aligner hears as context (clipped to the line).
CONTEXT_S = 0.05
#: espeak-ng's normal rate and the rates it speaks at, in words per minute.
ESPEAK_RATE = 175.0
ESPEAK_RATES = (80.0, 450.0)
#: A word spoken again is re-spoken at a new rate until its speech is within this share of the stretch.
FIT_TOLERANCE = 0.04
FIT_ATTEMPTS = 3
#: The shortest stretch a word is spoken again into: two aligner frames.
MIN_STRETCH_S = 0.02
#: The name of the edited audio a TTS shot's word edits write: ``edits-<first hex digits of its SHA-256>.wav``.
EDITED_AUDIO_STEM = "edits-"


def retype_word(editor: ShotEditor, index: int, text: str | None = None, phonemes: str | None = None,
                lexicon: Lexicon | None = None) -> WordReplacement:
    """Replace word ``index`` with ``text`` (its own text when None), said as ``phonemes`` if given.

    ``phonemes`` is the pronunciation of a one-word ``text`` (ARPAbet for an
    English line, IPA phones otherwise). ``lexicon`` gives pronunciations of
    the new words (the shot's recorded lexicon when None). Only the word's
    stretch is aligned again (recorded dialogue) or spoken again (a line
    espeak-ng spoke); :class:`EditError` says why when it cannot be (flite
    speech, the audio gone, text the audio does not say).
    """
    from .speech import text as text_module

    composed = editor.track()
    info = composed.info
    old = word_text(composed, index)
    new_text = old if text is None else " ".join(text.split())
    try:
        words = text_module.words(new_text, language=info.language)
    except UsdFaceError as exc:
        raise EditError(f"the new text of word {index}: {exc}") from exc
    if not words:
        raise EditError(f"the new text {new_text!r} has no words to say; delete the word's markers instead")
    lexicon = lexicon if lexicon is not None else _recorded_lexicon(info)
    pronunciation: tuple[str, ...] | None = None
    if phonemes is not None:
        if len(words) != 1:
            raise EditError(f"a pronunciation is one word's; {new_text!r} has {len(words)} words: retype them one at a time")
        pronunciation = _pronunciation(phonemes, info.language)
        lexicon = _with_entry(lexicon, words[0], pronunciation, info.language)
    start, end = editor.word_stretch(index)
    if end - start <= 0:
        raise EditError(f"word {index} ({old!r}) has no time of its own between its neighbours; move them apart first")
    if info.source == "tts":
        segments = _spoken_again(editor, info, new_text, start, end, lexicon)
    else:
        segments = _aligned_again(composed, editor.paths, index, new_text, start, end, lexicon)
    return editor.replace_word(index, new_text, segments, pronunciation=pronunciation)


def word_text(composed: ComposedTrack, index: int) -> str:
    """The text of word ``index`` as the composed track shows it."""
    for entry in composed.markers:
        if entry.active and entry.marker.word_index == index and entry.marker.word:
            return entry.marker.word
    known = sorted({c.marker.word_index for c in composed.markers if c.active and c.marker.word_index >= 0})
    shown = f"numbered {known[0]}..{known[-1]}" if known else "none"
    raise EditError(f"there is no word {index!r} on the track (its words: {shown})")


def _recorded_lexicon(info: TrackInfo) -> Lexicon | None:
    """The lexicon entries the shot recorded (its track's ``lexicon`` text), or None."""
    recorded = info.lexicon
    if not recorded:
        return None
    from .speech.lexicon import parse_lexicon

    return parse_lexicon(recorded, language=info.language)


def _pronunciation(phonemes: str, language: str) -> tuple[str, ...]:
    from .speech.lexicon import parse_pronunciation

    try:
        return tuple(parse_pronunciation(phonemes, language))
    except UsdFaceError as exc:
        raise EditError(f"pronunciation {phonemes!r}: {exc}") from exc


def _with_entry(lexicon: Lexicon | None, word: str, pronunciation: tuple[str, ...], language: str) -> Lexicon:
    """``lexicon`` (or an empty one) with ``word`` said only as ``pronunciation``."""
    from .speech.lexicon import Lexicon, entry_word

    entries = dict(lexicon.entries) if lexicon is not None else {}
    entries[entry_word(word, language)] = (pronunciation,)
    return Lexicon(language=language, entries=entries)


# -- recorded dialogue ---------------------------------------------------------
def _aligned_again(composed: ComposedTrack, paths: ShotPaths, index: int, text: str, start: float, end: float,
                   lexicon: Lexicon | None) -> tuple[PhonemeSegment, ...]:
    """The stretch's phones, aligned again with ``text`` between the words either side of it.

    The audio from the previous word's start to the next word's end (with
    :data:`CONTEXT_S` more, within the line) is aligned with those two words
    around ``text``, so the search and its transcript match test hear
    whole words; only the new words' phones are kept, cut to the stretch.
    """
    from .speech import phonemes_for_audio
    from .speech import text as text_module

    info = composed.info
    before, after = neighbours(composed, index, start, end)
    first = max(0.0, (before[0] if before else start) - CONTEXT_S)
    last = min(info.duration, (after[1] if after else end) + CONTEXT_S)
    clip = read_clip(track_audio(info, paths), first, last)
    said = " ".join(part for part in (before[2] if before else "", text, after[2] if after else "") if part)
    track = phonemes_for_audio(clip, transcript=said, language=info.language, lexicon=lexicon)
    offset = len(text_module.words(before[2], language=info.language)) if before else 0
    count = len(text_module.words(text, language=info.language))
    spoken = [s for s in track.segments if not s.is_silence]
    new = [replace(s, word_index=s.word_index - offset) for s in spoken if offset <= s.word_index < offset + count]
    if track.source != "alignment" or not new or any(s.word_index < 0 for s in spoken):
        why = "; ".join(track.warnings) or "the aligner found none of its words there"
        raise EditError(f"{text!r} could not be aligned between {start:.3f} s and {end:.3f} s ({why}): check the text "
                        "is what is said there, or give its pronunciation")
    for warning in track.warnings:
        log.warning("%s", warning)
    return clipped(new, first, start, end)


def neighbours(composed: ComposedTrack, index: int, start: float,
               end: float) -> tuple[tuple[float, float, str] | None, tuple[float, float, str] | None]:
    """(start, end, text) of the words just before and just after the stretch ``start``..``end`` of word ``index``, or None."""
    spans: dict[int, tuple[float, float, str]] = {}
    for entry in composed.markers:
        marker = entry.marker
        if entry.active and marker.word_index >= 0 and marker.word_index != index and marker.word:
            first, last, word = spans.get(marker.word_index, (marker.start, marker.end, marker.word))
            spans[marker.word_index] = (min(first, marker.start), max(last, marker.end), word)
    before = [span for span in spans.values() if span[1] <= start + 1e-6]
    after = [span for span in spans.values() if span[0] >= end - 1e-6]
    return max(before, key=lambda s: s[1], default=None), min(after, key=lambda s: s[0], default=None)


def track_audio(info: TrackInfo, paths: ShotPaths) -> Path:
    """The audio file of the composed track (a TTS word edit's, once there is one); :class:`EditError` when there is none."""
    if not info.audio:
        raise EditError("the shot has no audio to align or speak the word in again; speak or sync the line again")
    path = paths.folder / info.audio
    if not path.is_file():
        raise EditError(f"the shot's audio {Path(info.audio).name} is gone, so its words cannot be timed again; put the "
                        "file back, or speak or sync the line again")
    return path


def read_clip(path: Path, start: float, end: float) -> Audio:
    """Seconds ``start`` to ``end`` of an audio file, read alone (the rest of the file is not decoded)."""
    import soundfile

    from .speech.audio import from_samples

    try:
        with soundfile.SoundFile(path) as handle:
            rate = handle.samplerate
            first = min(int(round(start * rate)), handle.frames)
            handle.seek(first)
            samples = handle.read(max(int(round(end * rate)) - first, 0), dtype="float32", always_2d=True)
    except (soundfile.LibsndfileError, RuntimeError, ValueError) as exc:
        raise EditError(f"cannot read the shot's audio {path.name}: {exc}") from exc
    if not samples.size:
        raise EditError(f"the shot's audio {path.name} holds nothing from {start:.3f} s to {end:.3f} s")
    return from_samples(samples if samples.shape[1] > 1 else samples[:, 0], rate, path)


def clipped(segments: Sequence[PhonemeSegment], offset: float, start: float, end: float) -> tuple[PhonemeSegment, ...]:
    """``segments`` (timed from ``offset`` seconds into the line) in line time, cut to ``start``..``end``, silence in the gaps.

    >>> [(s.phoneme, s.start, s.end) for s in clipped([PhonemeSegment("AA", 0.0, 0.3, "a", 0)], 1.0, 1.1, 1.4)]
    [('AA', 1.1, 1.3), ('SIL', 1.3, 1.4)]
    """
    result: list[PhonemeSegment] = []
    cursor = start
    for segment in segments:
        first, last = max(segment.start + offset, start), min(segment.end + offset, end)
        if last - first <= 1e-9 or segment.is_silence:
            continue
        if first - cursor > 1e-9:
            result.append(PhonemeSegment(SILENCE, cursor, first))
        result.append(replace(segment, start=first, end=last))
        cursor = last
    if end - cursor > 1e-9:
        result.append(PhonemeSegment(SILENCE, cursor, end))
    return tuple(result)


# -- a line espeak-ng spoke ----------------------------------------------------
def _spoken_again(editor: ShotEditor, info: TrackInfo, text: str, start: float, end: float,
                  lexicon: Lexicon | None) -> tuple[PhonemeSegment, ...]:
    """The stretch spoken again as ``text``, spliced into a new audio file the edits layer plays."""
    import soundfile

    voice = espeak_voice(info.engine)
    source = track_audio(info, editor.paths)
    try:
        pcm, rate = soundfile.read(source, dtype="int16", always_2d=True)
    except (soundfile.LibsndfileError, RuntimeError, ValueError) as exc:
        raise EditError(f"cannot read the shot's audio {source.name}: {exc}") from exc
    first, last = int(round(start * rate)), min(int(round(end * rate)), pcm.shape[0])
    if last - first < MIN_STRETCH_S * rate:
        raise EditError(f"the word's stretch ({start:.3f}-{end:.3f} s) is too short to speak {text!r} into "
                        f"(under {MIN_STRETCH_S * 1000:.0f} ms of audio); move its neighbours apart first")
    samples, segments = fitted_speech(text, voice, last - first, rate, lexicon)
    spliced = pcm.copy()
    spliced[first:last] = samples[:, None]
    point_audio_at(editor, write_edited_audio(editor.paths, spliced, rate))
    return clipped(segments, first / rate, start, end)


def espeak_voice(engine: str) -> str:
    """The espeak-ng voice of a TTS track's ``engine`` text; :class:`EditError` for speech it cannot say again.

    >>> espeak_voice("espeak-ng 1.51 voice en-us+f3")
    'en-us+f3'
    >>> espeak_voice("flite 2.2 voice slt")
    Traceback (most recent call last):
    ...
    usdface.errors.EditError: this line was spoken by flite 2.2 voice slt, which cannot speak a word to a given length; speak the line again with the new text (or with espeak-ng, whose words can be spoken again)
    """
    name, _, voice = engine.partition(" voice ")
    if not name.startswith("espeak-ng") or not voice:
        said = engine or "an engine the shot does not name"
        raise EditError(f"this line was spoken by {said}, which cannot speak a word to a given length; speak the line again "
                        "with the new text (or with espeak-ng, whose words can be spoken again)")
    return voice.strip()


def fitted_speech(text: str, voice: str, samples: int, rate: int,
                  lexicon: Lexicon | None = None) -> tuple[np.ndarray, tuple[PhonemeSegment, ...]]:
    """``text`` said by espeak-ng in ``voice`` in exactly ``samples`` samples at ``rate`` Hz: 16-bit PCM and its phones.

    The speech (without espeak-ng's leading and trailing silence) is spoken
    faster or slower until it is within :data:`FIT_TOLERANCE` of the length,
    then centred in silence, or cut at its end where it is still too long.
    """
    target = samples / rate
    speed = ESPEAK_RATE
    speech, speech_rate, phones = _speak(text, voice, speed, lexicon)
    for _ in range(FIT_ATTEMPTS):
        length = speech.size / speech_rate
        if abs(length - target) <= FIT_TOLERANCE * target or not ESPEAK_RATES[0] < speed < ESPEAK_RATES[1]:
            break
        speed = float(np.clip(speed * length / target, *ESPEAK_RATES))
        speech, speech_rate, phones = _speak(text, voice, speed, lexicon)
    if speech_rate != rate:
        import soxr

        speech = np.round(soxr.resample(speech.astype(np.float32), speech_rate, rate)).clip(-32768, 32767).astype(np.int16)
    pad = max((samples - speech.size) // 2, 0)
    out = np.zeros(samples, dtype=np.int16)
    taken = speech[: samples - pad]
    out[pad: pad + taken.size] = taken
    shift = pad / rate
    return out, tuple(replace(p, start=p.start + shift, end=p.end + shift) for p in phones)


def _speak(text: str, voice: str, speed: float, lexicon: Lexicon | None) -> tuple[np.ndarray, int, tuple[PhonemeSegment, ...]]:
    """espeak-ng's speech of ``text`` at ``speed`` words per minute, without its silence at either end, and its phones from 0."""
    import tempfile

    import soundfile

    from .speech import synthesize

    with tempfile.TemporaryDirectory(prefix="usdface-word-") as folder:
        wav = Path(folder) / "word.wav"
        try:
            track: PhonemeTrack = synthesize(text, out_wav=wav, engine="espeak-ng", voice=voice, rate=round(speed),
                                             lexicon=lexicon)
        except UsdFaceError as exc:
            raise EditError(f"espeak-ng could not say {text!r} in voice {voice} again: {exc}; speak the line again") from exc
        pcm, rate = soundfile.read(wav, dtype="int16")
    said = [s for s in track.segments if not s.is_silence]
    if not said:
        raise EditError(f"espeak-ng said nothing for {text!r}; retype the word with something it can say")
    first, last = int(round(said[0].start * rate)), int(round(said[-1].end * rate))
    offset = first / rate
    return pcm[first:last], rate, tuple(replace(s, start=s.start - offset, end=s.end - offset) for s in track.segments
                                        if s.end > said[0].start and s.start < said[-1].end)


def write_edited_audio(paths: ShotPaths, pcm: np.ndarray, rate: int) -> Path:
    """Write a TTS shot's edited audio as ``edits-<hash>.wav`` in its folder (atomically; an equal file is kept)."""
    import io

    import soundfile

    from .fileio import atomic_write_bytes

    buffer = io.BytesIO()
    soundfile.write(buffer, pcm, rate, subtype="PCM_16", format="WAV")
    data = buffer.getvalue()
    path = paths.folder / f"{EDITED_AUDIO_STEM}{hashlib.sha256(data).hexdigest()[:16]}.wav"
    if not path.is_file() or path.read_bytes() != data:
        atomic_write_bytes(path, data)
    return path


def point_audio_at(editor: ShotEditor, audio: Path) -> None:
    """Make the track's audio ``audio`` (a file of the shot folder) in the edits layer; saving the edits makes ``/Shot/Audio`` play it."""
    from pxr import Sdf

    from .usd.shot import TRACK_PRIM

    editor.stage.GetPrimAtPath(TRACK_PRIM).GetAttribute("audio").Set(Sdf.AssetPath(os.path.relpath(audio, editor.paths.folder)))


@dataclass(frozen=True)
class Rederived:
    """What :func:`rederive` did: the track's new options, the edits that no longer apply (kept), and warnings."""

    info: TrackInfo
    orphans: tuple[Orphan, ...]
    warnings: tuple[str, ...] = ()


def rederive(shot: str | os.PathLike[str], reduction: int | None = None, interpolation: str | None = None,
             modifier: float | None = None, visemes: str | None = None, expected_version: str | None = None) -> Rederived:
    """Make ``track.usda`` again from the line's stored phones with other options, keep the edits, and re-bake.

    Options left None keep the track's. A new reduction level without a
    viseme set gives the level's own Flemming-Dobbs set (as ``speak`` does);
    an industry set is kept. Each word edit's markers are derived again for
    the new set, and a person's viseme choices the new set lacks become its
    nearest viseme (both are written into ``edits.usda``, the person's own
    command asking for it). Edits whose marker the new options no longer
    make are kept and listed in :attr:`Rederived.orphans`. With
    ``expected_version``, refuse unless ``edits.usda`` is still that version.

    A shot made before the phones were stored has its phones rebuilt from
    its generated markers, each marker's phonemes sharing its span evenly,
    with a warning in :attr:`Rederived.warnings` (dropped phonemes keep
    their time; the reduction's lengthening is not undone, so times may
    differ by milliseconds from a fresh sync); the rebuilt phones are not
    stored, so the warning stays until the line is spoken or synced again.
    When anything fails, ``track.usda`` is put back as it was.
    """
    from .pipeline import ShotOptions
    from .usd.bake import bake
    from .usd.edits import ShotEditor, edit_lock
    from .usd.layers import save_layer_text
    from .usd.track_prims import read_track, write_track_layer
    from .visemes import markers_from_phonemes, resolve_reduction
    from .visemes.reduction import LADDER

    editor = ShotEditor(shot, expected_version=expected_version)
    paths = editor.paths
    generated = generated_track(paths)
    info, phones, warnings = generated.info, generated.phones, list(generated.warnings)
    level = info.reduction if reduction is None else reduction
    chosen = visemes if visemes is not None else (
        "fd16" if reduction is not None and info.viseme_set in LADDER else info.viseme_set)
    options = ShotOptions(visemes=chosen, reduction=level, interpolation=interpolation or info.interpolation,
                          modifier=info.modifier if modifier is None else modifier)
    viseme_set = resolve_reduction(chosen, level).viseme_set
    new_info = replace(info, viseme_set=viseme_set, reduction=level, interpolation=options.interpolation,
                       modifier=float(options.modifier))
    line = PhonemeTrack(phones, info.duration, _source(info.source), info.engine, info.transcript, language=info.language)
    markers = markers_from_phonemes(line, viseme_set=viseme_set, reduction=level)
    with edit_lock(paths):  # no other edit or derivation pairs its edits with this track.usda
        before = paths.track.read_bytes()
        try:
            write_track_layer(paths.track, new_info, markers, generated.expressions, phones=() if generated.rebuilt else phones)
            editor.rederive_word_edits()
            converted = _converted_visemes(editor, info.viseme_set, viseme_set)
            if editor.layer.dirty:
                editor.save()
            else:
                bake(paths.shot, written=markers)
        except BaseException:
            save_layer_text(before.decode("utf-8"), paths.track)
            editor.discard()
            raise
    if converted:
        warnings.append(f"{len(converted)} viseme choices are not in {viseme_set} and show its nearest visemes now: "
                        + ", ".join(converted))
    composed = read_track(editor.stage, generated_layer=str(paths.track.resolve()))
    return Rederived(new_info, composed.orphans, tuple(warnings))


def _source(source: str) -> Source:
    """A track's ``source`` as a PhonemeTrack takes it (an unknown one reads as hand-made)."""
    known: tuple[Source, ...] = get_args(Source)
    return next((s for s in known if s == source), "manual")


@dataclass(frozen=True)
class GeneratedTrack:
    """What ``track.usda`` holds alone: its info, phones (rebuilt from the markers when not stored) and expression keys."""

    info: TrackInfo
    phones: tuple[PhonemeSegment, ...]
    expressions: tuple[ExpressionKey, ...]
    rebuilt: bool = False

    @property
    def warnings(self) -> tuple[str, ...]:
        """What a person should know about these phones (that they were rebuilt)."""
        if not self.rebuilt:
            return ()
        return ("the shot was made before usdface stored a line's phones: they were rebuilt from its markers (merged "
                "phonemes share their marker's time evenly); speak or sync the line again for exact times",)


def generated_track(paths: ShotPaths) -> GeneratedTrack:
    """The generated layer of a shot read on its own (no edit composed in), under a ``/Shot`` that defines it."""
    from pxr import Sdf, Usd

    from .usd.shot import SHOT_PRIM
    from .usd.track_prims import read_phones, read_track

    if not paths.track.is_file():
        raise EditError(f"the shot has no {paths.track.name} to derive again; speak or sync the line again")
    root = Sdf.Layer.CreateAnonymous(".usda")
    root.subLayerPaths = [str(paths.track.resolve())]
    Sdf.PrimSpec(root, SHOT_PRIM.name, Sdf.SpecifierDef)
    stage = Usd.Stage.Open(root)
    composed = read_track(stage)
    phones = tuple(read_phones(stage))
    if phones:
        return GeneratedTrack(composed.info, phones, composed.expressions)
    rebuilt = phones_from_markers([c.marker for c in composed.markers], composed.info.duration)
    return GeneratedTrack(composed.info, rebuilt, composed.expressions, rebuilt=True)


def phones_from_markers(markers: Sequence[VisemeMarker], duration: float) -> tuple[PhonemeSegment, ...]:
    """Phones rebuilt from generated markers: each marker's phonemes share its span evenly, silence in the gaps.

    >>> from usdface.visemes.markers import VisemeMarker
    >>> [(p.phoneme, p.start, p.end) for p in phones_from_markers([VisemeMarker("w000_p00", "LTD", 0.1, 0.2, ("L", "D"), "old", 0)], 0.4)]
    [('SIL', 0.0, 0.1), ('L', 0.1, 0.2), ('D', 0.2, 0.30000000000000004), ('SIL', 0.30000000000000004, 0.4)]
    """
    from .track import fill_silence

    phones: list[PhonemeSegment] = []
    for marker in sorted(markers, key=lambda m: m.start):
        spoken = [p for p in marker.phonemes if p != SILENCE]
        if not spoken or marker.duration <= 0 or (phones and marker.start < phones[-1].end - 1e-9):
            continue
        share = marker.duration / len(spoken)
        for k, phoneme in enumerate(spoken):
            end = marker.start + marker.duration if k == len(spoken) - 1 else marker.start + (k + 1) * share
            phones.append(PhonemeSegment(phoneme, marker.start + k * share, end, marker.word, marker.word_index))
    return fill_silence(phones, duration)


def _converted_visemes(editor: ShotEditor, old_set: str, new_set: str) -> list[str]:
    """A person's viseme choices (overrides and inserted markers) that ``new_set`` lacks, set to its nearest viseme."""
    from .usd.shot import TRACK_PRIM
    from .visemes import viseme_set
    from .visemes.sets import convert

    known = set(viseme_set(new_set).visemes)
    track = editor.layer.GetPrimAtPath(TRACK_PRIM)
    changed = []
    for spec in track.nameChildren if track else ():
        if "viseme" not in spec.attributes:
            continue
        attribute = spec.attributes["viseme"]
        value = attribute.default
        if not isinstance(value, str) or value in known:
            continue
        try:
            nearest = convert(value, old_set, new_set)
        except UsdFaceError:
            continue  # not a viseme of the old set either: the bake names it
        attribute.default = nearest
        changed.append(f"{spec.name} {value} -> {nearest}")
    return changed
