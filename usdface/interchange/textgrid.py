"""Praat TextGrid with a words tier and a phones tier (the layout forced aligners such as MFA write).

Export writes two interval tiers, ``words`` and ``phones``, over the whole
line (Praat's long text format, blank intervals for silence). Phones come
from the composed markers: a marker that merged several phonemes is split
into equal parts, and dropped markers keep their own phoneme (clipped where
the neighbour that absorbed them overlaps). Import reads the tiers whose
names contain "word" and "phone" (case-insensitive), and ``""``, ``sil``,
``sp``, ``spn`` and ``<eps>`` as silence. Phone labels are ARPAbet, with or
without stress digits, in English (the default); in any other language
(``language=``, an espeak-ng code) they are IPA phones, as espeak-ng and
MFA's IPA models write them (``ʁ``, ``ɔ̃``, ``tʃ``; stress marks read as
stress). It gives a :class:`~usdface.track.PhonemeTrack` (``source="manual"``),
which becomes visemes the way aligned speech does. Export writes the phones
as the track holds them: ARPAbet for English, IPA for the other languages.
It reads Praat's long and short text formats and praatio's JSON layouts;
other JSON (another tool's events) is refused as not a TextGrid.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from praatio import textgrid as praat
from praatio.utilities.errors import PraatioException

from ..errors import InputFileError, PhonemeError
from ..phonemes import from_cmu
from ..track import DEFAULT_LANGUAGE, NO_STRESS, SILENCE, PhonemeSegment, PhonemeTrack, fill_silence
from .model import ImportedTrack, ShotTrack

SILENCE_LABELS = frozenset({"", "sil", "sp", "spn", "<eps>", "<sil>"})
WORDS, PHONES = "words", "phones"


def phone_intervals(track: ShotTrack) -> list[tuple[float, float, str]]:
    """(start, end, phone) of every phoneme of the composed markers, without silence (ARPAbet in English, else IPA)."""
    intervals: list[tuple[float, float, str]] = []
    for marker in sorted(track.all_markers, key=lambda m: m.start):
        phones = [p for p in marker.phonemes if p != SILENCE]
        if not phones or marker.duration <= 0:
            continue
        step = marker.duration / len(phones)
        for number, phone in enumerate(phones):
            start = max(marker.start + number * step, intervals[-1][1] if intervals else 0.0)
            end = marker.start + (number + 1) * step
            if end - start > 1e-6:
                intervals.append((round(start, 6), round(end, 6), phone))
    return intervals


def to_textgrid(track: ShotTrack) -> str:
    """The TextGrid text (long format) of the track."""
    grid = praat.Textgrid()
    end = round(track.duration, 6)
    words = [(round(w.start, 6), round(w.end, 6), w.text) for w in track.words()]
    grid.addTier(praat.IntervalTier(WORDS, words, 0.0, end))
    grid.addTier(praat.IntervalTier(PHONES, phone_intervals(track), 0.0, end))
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "out.TextGrid"
        grid.save(str(out), format="long_textgrid", includeBlankSpaces=True, reportingMode="error")
        return out.read_text(encoding="utf-8")


def export_textgrid(shot: Path) -> bytes:
    """The registry's exporter."""
    return to_textgrid(ShotTrack.from_shot(shot)).encode()


def _tier(grid: praat.Textgrid, kind: str, path: Path) -> praat.IntervalTier | None:
    for name in grid.tierNames:
        if kind[:-1] in name.lower():
            tier = grid.getTier(name)
            if not isinstance(tier, praat.IntervalTier):
                raise InputFileError(f"{path}: tier {name!r} is a point tier; {kind} need an interval tier")
            return tier
    return None


_NOT_JSON = object()
_JSON_KINDS = {dict: "an object", list: "a list", str: "a string", int: "a number", float: "a number", bool: "a boolean"}


def _json_document(path: Path) -> object:
    """The file's content when it is JSON (of any shape), else ``_NOT_JSON``."""
    try:
        return json.loads(path.read_bytes())
    except (ValueError, RecursionError):
        return _NOT_JSON
    except OSError as exc:
        raise InputFileError(f"cannot read {path}: {exc.strerror}") from None


def _open_textgrid(path: Path) -> praat.Textgrid:
    """Praat's long or short text format, or praatio's JSON layouts; anything else is refused."""
    document = _json_document(path)
    if document is not _NOT_JSON and not (isinstance(document, dict) and "tiers" in document):
        kind = _JSON_KINDS.get(type(document), "null")
        raise InputFileError(f"{path} holds JSON ({kind}) that is not a TextGrid; name the format with --format")
    try:
        grid = praat.openTextgrid(str(path), includeEmptyIntervals=False, reportingMode="silence")
    except (PraatioException, ValueError, IndexError, UnicodeDecodeError, RecursionError) as exc:
        raise InputFileError(f"{path} is not a readable TextGrid: {exc}") from None
    except (KeyError, TypeError, AttributeError) as exc:
        if document is _NOT_JSON:
            raise
        # praatio walks a JSON document as its own layout without checking it.
        raise InputFileError(f"{path} holds JSON that is not laid out as a TextGrid ({type(exc).__name__}: {exc})") from None
    names = [name for name in grid.tierNames if not isinstance(name, str)]
    if names:
        raise InputFileError(f"{path}: tier name {names[0]!r} is not text")
    return grid


def _ipa_phone(label: str, path: Path, start: float) -> tuple[str, int]:
    """An IPA phone label as a track holds it (NFC, no stress marks) and its stress."""
    from ..ipa import features, normalise

    phone = normalise(label)
    try:
        features(phone)
    except PhonemeError as exc:
        raise PhonemeError(f"{path}: phone {label!r} at {start:.3f} s is not an IPA phone usdface knows ({exc})") from None
    stress = 1 if "ˈ" in label else 2 if "ˌ" in label else NO_STRESS
    return phone, stress


def read_textgrid(path: Path, language: str = DEFAULT_LANGUAGE) -> ImportedTrack:
    """The phonemes (with words) of a TextGrid's phones and words tiers; IPA labels in a ``language`` other than English."""
    from ..languages import is_english

    english = is_english(language)
    grid = _open_textgrid(path)
    phones = _tier(grid, PHONES, path)
    if phones is None:
        raise InputFileError(f"{path} has no phones tier (tiers: {', '.join(grid.tierNames) or 'none'})")
    words_tier = _tier(grid, WORDS, path)
    words = [entry for entry in (words_tier.entries if words_tier else ()) if entry.label.strip().lower() not in SILENCE_LABELS]
    segments = []
    for entry in phones.entries:
        label = entry.label.strip()
        if label.lower() in SILENCE_LABELS:
            continue
        if not english:
            phoneme, stress = _ipa_phone(label, path, entry.start)
        else:
            try:
                phoneme, stress = from_cmu(label)
            except PhonemeError:
                raise PhonemeError(f"{path}: phone {label!r} at {entry.start:.3f} s is not ARPAbet; an IPA phones tier is read "
                                   "with the language spoken (--language fr, ...)") from None
        middle = (entry.start + entry.end) / 2
        index = next((i for i, w in enumerate(words) if w.start <= middle < w.end), -1)
        segments.append(
            PhonemeSegment(phoneme, float(entry.start), float(entry.end), words[index].label if index >= 0 else "", index,
                           stress)
        )
    duration = float(grid.maxTimestamp)
    transcript = " ".join(w.label for w in words)
    try:
        track = PhonemeTrack(fill_silence(segments, duration), duration, "manual", "textgrid", transcript, language=language)
    except ValueError as exc:
        raise InputFileError(f"{path}: {exc}") from None
    return ImportedTrack("textgrid", duration, phonemes=track, transcript=transcript)
