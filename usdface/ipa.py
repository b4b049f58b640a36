"""IPA phones described by articulatory features, and their nearest English phonemes.

A phone is what espeak-ng writes for one phoneme event: one or more IPA
letters with diacritics, such as ``ɔ̃``, ``øː``, ``mʲ``, ``ts`` or ``aɪ``
(two letters make an affricate or a diphthong). :func:`features` parses it
against the inventory of ``speech/data/ipa.toml`` (the IPA chart: place,
manner and voicing of consonants; height, backness and rounding of vowels;
nasality and length from diacritics). An unknown letter is a
:class:`~usdface.errors.PhonemeError` that names it.

Languages other than English reach the English-defined viseme sets and the
English acoustic model through :func:`nearest_english` and
:func:`english_phones`: the ARPAbet phonemes whose features are closest, by a
distance in which the lips weigh most.

>>> features("ɔ̃").rounded, features("ɔ̃").nasal, features("øː").long
(True, True, True)
>>> nearest_english("y")[0], nearest_english("ʁ")[0], nearest_english("ɸ")[0]
('UW', 'R', 'P')
>>> english_phones("ts"), english_phones("aɪ"), english_phones("mʲ")
(('T', 'S'), ('AY',), ('M',))
"""

from __future__ import annotations

import tomllib
import unicodedata
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from typing import Any

from .errors import PhonemeError

DATA_FILE = Path(__file__).resolve().parent / "speech" / "data" / "ipa.toml"

VOWEL, CONSONANT = "vowel", "consonant"
LIP_PLACES = frozenset({"bilabial", "labiodental"})


@dataclass(frozen=True)
class Segment:
    """One IPA letter of a phone with the features its diacritics give it."""

    letter: str
    kind: str
    place: str = ""
    manner: str = ""
    voiced: bool = True
    rounded: bool = False
    height: float = 0.0
    backness: float = 0.0
    nasal: bool = False
    long: bool = False
    rhotic: bool = False
    palatalized: bool = False


@dataclass(frozen=True)
class PhoneFeatures:
    """The features of a whole phone: its segments, and a class for the phone.

    ``kind`` is ``vowel`` when any segment is a vowel (a diphthong has two),
    else ``consonant``; ``manner`` is ``affricate`` for a stop with a
    fricative release. The other fields are the first segment's (for a
    vowel phone, its first vowel's).
    """

    phone: str
    segments: tuple[Segment, ...]
    kind: str
    place: str
    manner: str
    voiced: bool
    rounded: bool
    height: float
    backness: float
    nasal: bool
    long: bool
    rhotic: bool

    @property
    def is_diphthong(self) -> bool:
        """Whether the phone glides between vowels (or ends a vowel in a consonant)."""
        return self.kind == VOWEL and len(self.segments) > 1

    @property
    def is_bilabial(self) -> bool:
        """Whether the lips close for it (a bilabial stop or nasal, a trill or click of the lips)."""
        return self.kind == CONSONANT and any(s.place == "bilabial" and s.manner in ("stop", "nasal", "trill") for s in self.segments)


@cache
def _table() -> dict[str, Any]:
    with DATA_FILE.open("rb") as handle:
        return tomllib.load(handle)


@cache
def _letters() -> dict[str, Segment]:
    table = _table()
    letters: dict[str, Segment] = {}
    for letter, entry in table["consonants"].items():
        letters[letter] = Segment(letter, CONSONANT, entry["place"], entry["manner"], entry["voiced"],
                                  rounded=entry.get("rounded", False), rhotic=entry.get("rhotic", False))
    for letter, entry in table["vowels"].items():
        letters[letter] = Segment(letter, VOWEL, voiced=True, rounded=entry["rounded"], height=table["heights"][entry["height"]],
                                  backness=table["backnesses"][entry["backness"]], rhotic=entry.get("rhotic", False))
    return letters


def _modified(segment: Segment, change: dict[str, Any]) -> Segment:
    heights = sorted(_table()["heights"].values())
    if change.get("place"):
        return replace(segment, place=change["place"]) if segment.kind == CONSONANT else segment
    if change.get("lower") or change.get("raise"):
        index = min(range(len(heights)), key=lambda k: abs(heights[k] - segment.height))
        index = max(0, index - 1) if change.get("lower") else min(len(heights) - 1, index + 1)
        return replace(segment, height=heights[index])
    if change.get("centralise"):
        return replace(segment, backness=0.5)
    fields = {key: value for key, value in change.items() if key in ("long", "nasal", "rounded", "voiced", "rhotic", "palatalized")}
    return replace(segment, **fields)


@cache
def features(phone: str) -> PhoneFeatures:
    """The articulatory features of one IPA phone (PhonemeError for an unknown letter)."""
    table = _table()
    aliases, modifiers = table["espeak"], table["modifiers"]
    ignored, prenasal = set(modifiers["ignored"]["marks"]), set(table["prenasal"]["marks"])
    dropped = set(table["dropped"]["marks"])
    text = "".join(aliases.get(ch, ch) for ch in unicodedata.normalize("NFC", phone) if ch not in dropped and ch not in "ˈˌ")
    text = unicodedata.normalize("NFD", text).replace("c\u0327", "ç")
    segments: list[Segment] = []
    for char in text:
        letter = _letters().get(char)
        if letter is not None:
            if char == "h" and segments and segments[-1].kind == CONSONANT and segments[-1].manner == "stop":
                continue  # espeak-ng writes aspiration as a plain h after a stop (ph, ts.h)
            if segments and segments[-1] == letter and letter.kind == VOWEL:
                segments[-1] = replace(segments[-1], long=True)  # a doubled vowel is a long one (aa)
                continue
            segments.append(letter)
        elif char in modifiers and char != "ignored":
            if segments:
                segments[-1] = _modified(segments[-1], modifiers[char])
        elif char in ignored or char in prenasal or unicodedata.category(char) == "Mn":
            continue
        else:
            raise PhonemeError(f"unknown IPA letter {char!r} (U+{ord(char):04X}) in phone {phone!r}")
    if not segments:
        raise PhonemeError(f"phone {phone!r} has no IPA letter")
    return _whole(phone, tuple(segments))


def _whole(phone: str, segments: tuple[Segment, ...]) -> PhoneFeatures:
    vowels = [s for s in segments if s.kind == VOWEL]
    first = vowels[0] if vowels else segments[0]
    manner = first.manner
    if not vowels and len(segments) > 1 and segments[0].manner == "stop" and segments[1].manner in ("fricative", "lateral-fricative"):
        manner = "affricate"
    return PhoneFeatures(
        phone=phone, segments=segments, kind=VOWEL if vowels else CONSONANT, place=first.place, manner=manner,
        voiced=first.voiced, rounded=first.rounded, height=first.height, backness=first.backness,
        nasal=any(s.nasal for s in segments), long=any(s.long for s in segments), rhotic=first.rhotic,
    )


def _manner_distance(a: str, b: str) -> float:
    manners = _table()["manners"]
    first, second = manners[a], manners[b]
    return (abs(first["degree"] - second["degree"]) + (first.get("nasal", False) != second.get("nasal", False))
            + (first.get("lateral", False) != second.get("lateral", False)))


def segment_distance(a: Segment, b: Segment) -> float:
    """The weighted feature distance of two segments (the lips weigh most)."""
    weights = _table()["weights"]
    if a.kind != b.kind:
        return float(weights["kind"])
    if a.kind == VOWEL:
        return float(weights["height"] * abs(a.height - b.height) + weights["backness"] * abs(a.backness - b.backness)
                     + weights["rounded"] * (a.rounded != b.rounded) + weights["rhotic"] * (a.rhotic != b.rhotic))
    places = _table()["places"]
    lips = (a.place in LIP_PLACES) != (b.place in LIP_PLACES) or (a.place in LIP_PLACES and a.place != b.place)
    return float(weights["place"] * abs(places[a.place] - places[b.place]) + weights["lips"] * lips
                 + weights["manner"] * _manner_distance(a.manner, b.manner) + weights["voiced"] * (a.voiced != b.voiced)
                 + weights["rounded"] * (a.rounded != b.rounded) + weights["rhotic"] * (a.rhotic != b.rhotic))


def from_arpabet(phoneme: str) -> str:
    """The IPA phone an English ARPAbet phoneme is written as (the inventory's ``[english]`` table).

    >>> from_arpabet("M"), from_arpabet("UW"), from_arpabet("F")
    ('m', 'u', 'f')
    """
    return str(_table()["english"][phoneme])


@cache
def _english() -> dict[str, PhoneFeatures]:
    excluded = set(_table()["nearest"]["excluded"])
    return {phoneme: features(ipa) for phoneme, ipa in _table()["english"].items() if phoneme not in excluded}


@cache
def nearest_english(phone: str, count: int = 3) -> tuple[str, ...]:
    """The ``count`` ARPAbet phonemes closest to ``phone``'s first segment, nearest first.

    English diphthongs and affricates are compared by their first segment,
    with a small cost, so that a monophthong wins over them when both fit.
    """
    target = _primary(features(phone))
    two_part = float(_table()["weights"]["two_part"])

    def cost(item: tuple[str, PhoneFeatures]) -> float:
        english = item[1]
        extra = two_part if len(english.segments) > 1 else 0.0
        if english.manner == "affricate" and target.kind == CONSONANT:
            release = english.segments[1]
            return min(segment_distance(target, english.segments[0]), segment_distance(target, release)) + extra + 0.5
        return segment_distance(target, english.segments[0]) + extra

    ranked = sorted(_english().items(), key=cost)
    return tuple(name for name, _ in ranked[:count])


def _primary(phone: PhoneFeatures) -> Segment:
    """The segment that stands for a phone: its first vowel, else its first consonant."""
    return next((s for s in phone.segments if s.kind == phone.kind), phone.segments[0])


@cache
def english_phones(phone: str) -> tuple[str, ...]:
    """ARPAbet phonemes that sound like ``phone``, one per segment (English pairs kept whole).

    A pair of segments that is itself an English phoneme (an affricate such as
    ``tʃ``, a diphthong such as ``aɪ``) becomes that phoneme; a long vowel
    or a doubled letter is one phoneme.
    """
    segments = features(phone).segments
    english = _english()
    result: list[str] = []
    index = 0
    while index < len(segments):
        if index + 1 < len(segments):
            pair = _pair_match(segments[index], segments[index + 1], english)
            if pair:
                result.append(pair)
                index += 2
                continue
        single = _whole(phone, (replace(segments[index], long=False),))
        result.append(_nearest_single(single))
        index += 1
    return tuple(result)


def _pair_match(first: Segment, second: Segment, english: dict[str, PhoneFeatures]) -> str | None:
    for name, candidate in english.items():
        if len(candidate.segments) == 2 and all(
            segment_distance(mine, theirs) < _table()["nearest"]["pair_distance"] for mine, theirs in zip((first, second), candidate.segments)
        ):
            return name
    return None


def _nearest_single(phone: PhoneFeatures) -> str:
    segment = phone.segments[0]
    candidates = {name: f for name, f in _english().items() if len(f.segments) == 1 or f.kind == VOWEL}
    return min(candidates, key=lambda name: segment_distance(segment, candidates[name].segments[0])
               + (float(_table()["weights"]["two_part"]) if len(candidates[name].segments) > 1 else 0.0))


@cache
def face_phoneme(phone: str) -> str:
    """The ARPAbet phoneme that stands for ``phone`` on the face (its viseme's phoneme).

    A phone that closes the lips anywhere stands for its bilabial; an
    affricate with no English equivalent for its release (``ts`` for S,
    ``pf`` for P by the first rule); any other phone for its first English
    phoneme (a diphthong for its English diphthong or its nucleus).

    >>> face_phoneme("ts"), face_phoneme("tʃ"), face_phoneme("pf"), face_phoneme("aɪ"), face_phoneme("ɔ̃")
    ('S', 'CH', 'P', 'AY', 'AO')
    """
    whole = features(phone)
    for segment in whole.segments:
        if whole.kind == CONSONANT and segment.place == "bilabial" and segment.manner in ("stop", "nasal", "trill"):
            return _nearest_single(_whole(phone, (segment,)))
    english = english_phones(phone)
    if whole.manner == "affricate" and len(english) > 1:
        return english[1]
    return english[0]


def articulation_class(phone: str) -> str:
    """The Flemming–Dobbs class name of an IPA phone, from its features (see ``[classes]``).

    >>> articulation_class("ʁ"), articulation_class("j"), articulation_class("ts"), articulation_class("aɪ")
    ('liquid', 'glide', 'affricate', 'diphthong')
    """
    whole = features(phone)
    if whole.kind == VOWEL:
        return "diphthong" if whole.is_diphthong else "unitary"
    classes = _table()["classes"]
    if whole.manner == "approximant" and whole.place in classes["glide_places"]:
        return "glide"
    if whole.rhotic and whole.manner == "fricative":
        return "liquid"
    return str(classes[whole.manner])


@cache
def normalise(phone: str) -> str:
    """``phone`` as a track stores it: NFC, espeak-ng's ASCII letters as IPA, no stress, tone or variant marks.

    >>> normalise("ˈaː1"), normalise("tS"), normalise("d-"), normalise("ts.h")
    ('aː', 'tʃ', 'd', 'ts.h')
    """
    table = _table()
    aliases = table["espeak"]
    dropped = set(table["dropped"]["marks"])
    text = "".join(aliases.get(ch, "ː" if ch == ":" else ch) for ch in unicodedata.normalize("NFC", phone)
                   if ch not in "ˈˌ" and ch not in dropped)
    return unicodedata.normalize("NFC", text)


def is_ipa_phone(phone: str) -> bool:
    """Whether ``phone`` is a normalised IPA phone of the inventory (ARPAbet names are not)."""
    if not phone or phone != normalise(phone):
        return False
    try:
        features(phone)
    except PhonemeError:
        return False
    return True
