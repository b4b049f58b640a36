"""The phoneme inventory, its classes, and conversions from engine phone sets.

The canonical phonemes are the thesis's American-English inventory as ARPAbet
names without stress digits (stress is a separate number), plus ``SIL``.
Each speech engine has its own phone symbols; the functions here map them on
the inventory. The tables live in ``speech/data/phonemes.toml``.

Tracks of other languages hold IPA phones (:mod:`usdface.ipa`); the class,
vowel and phoneme tests here take them too, from their articulatory features.

>>> phoneme_class("AY").value
'diphthong'
>>> from_cmu("AH0")
('AH', 0)
>>> [p for p, _ in from_espeak("aI3")]
['AY', 'ER']
>>> phoneme_class("ʁ").value, is_vowel("ɔ̃"), is_phoneme("ts")
('liquid', True, True)

The thesis: Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis, DigiPen Institute of Technology, 2008.
"""

from __future__ import annotations

import enum
import logging
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

from . import ipa
from .errors import PhonemeError
from .track import NO_STRESS, SILENCE

log = logging.getLogger(__name__)

DATA_FILE = Path(__file__).resolve().parent / "speech" / "data" / "phonemes.toml"

ARPABET_VOWELS = frozenset(
    {"AA", "AE", "AH", "AO", "AW", "AX", "AY", "EH", "ER", "EY", "IH", "IY", "OW", "OY", "UH", "UW", "YU"}
)


class PhonemeClass(str, enum.Enum):
    """The articulation classes of Flemming and Dobbs (thesis chapter 2.7)."""

    UNITARY = "unitary"
    DIPHTHONG = "diphthong"
    GLIDE = "glide"
    LIQUID = "liquid"
    NASAL = "nasal"
    FRICATIVE = "fricative"
    PLOSIVE = "plosive"
    AFFRICATE = "affricate"
    SILENCE = "silence"


@cache
def _table() -> dict[str, Any]:
    with DATA_FILE.open("rb") as handle:
        return tomllib.load(handle)


@cache
def inventory() -> tuple[str, ...]:
    """The canonical phonemes (without ``SIL``), in the thesis's table order.

    >>> len(inventory()), "AX" in inventory(), SILENCE in inventory()
    (41, True, False)
    """
    return tuple(_table()["inventory"]["phonemes"])


@cache
def _classes() -> dict[str, PhonemeClass]:
    return {p: PhonemeClass(name) for name, members in _table()["classes"].items() for p in members}


def is_phoneme(name: str) -> bool:
    """Whether ``name`` is a canonical phoneme, ``SIL`` or an IPA phone."""
    return name == SILENCE or name in _classes() or ipa.is_ipa_phone(name)


def is_canonical(name: str) -> bool:
    """Whether ``name`` is a canonical phoneme or ``SIL``: an ARPAbet name, which no IPA phone is."""
    return name in _classes()


def phoneme_class(phoneme: str) -> PhonemeClass:
    """The articulation class of a canonical phoneme (``SIL`` is silence) or of an IPA phone."""
    known = _classes().get(phoneme)
    if known is not None:
        return known
    if ipa.is_ipa_phone(phoneme):
        return PhonemeClass(ipa.articulation_class(phoneme))
    raise PhonemeError(f"unknown phoneme {phoneme!r}; expected one of {', '.join(inventory())}, {SILENCE} or an IPA phone")


def members(phoneme_class_: PhonemeClass | str) -> tuple[str, ...]:
    """The phonemes of one class, in inventory order.

    >>> members("affricate")
    ('CH', 'JH')
    """
    wanted = PhonemeClass(phoneme_class_)
    return tuple(p for p, c in _classes().items() if c is wanted)


def is_vowel(phoneme: str) -> bool:
    """Whether the phoneme carries stress (the vowels, diphthongs included; IPA vowels too)."""
    if phoneme in ARPABET_VOWELS:
        return True
    return phoneme not in _classes() and ipa.is_ipa_phone(phoneme) and ipa.features(phoneme).kind == ipa.VOWEL


def default_stress(phoneme: str) -> int:
    """Stress to assume when a source gives none: 0 for vowels, none for others."""
    return 0 if is_vowel(phoneme) else NO_STRESS


def from_cmu(phone: str) -> tuple[str, int]:
    """A CMU dictionary phone (``AH0``, ``T``) as (phoneme, stress)."""
    name = phone.strip().upper()
    stress = NO_STRESS
    if name and name[-1].isdigit():
        name, stress = name[:-1], int(name[-1])
    if name not in _classes() or name == SILENCE:
        raise PhonemeError(f"unknown CMU phone {phone!r}")
    return name, stress


def from_pocketsphinx(phone: str) -> str:
    """A pocketsphinx phone (ARPAbet, ``SIL`` or a ``+NOISE+`` filler) as a phoneme."""
    name = phone.strip().upper()
    if name == SILENCE or name.startswith("+") or name.startswith("<"):
        return SILENCE
    if name not in _classes():
        raise PhonemeError(f"unknown pocketsphinx phone {phone!r}")
    return name


def from_flite(phone: str) -> str:
    """A flite phone (lower-case ARPAbet, ``pau``, ``ax``) as a phoneme.

    >>> from_flite("pau"), from_flite("ax"), from_flite("hh")
    ('SIL', 'AH', 'HH')
    """
    special = _table()["flite"]["map"]
    if phone in special:
        return special[phone]
    name = phone.upper()
    if name not in _classes() or name == SILENCE:
        raise PhonemeError(f"unknown flite phone {phone!r}")
    return name


def from_espeak(mnemonic: str) -> tuple[tuple[str, float], ...]:
    """An espeak-ng en-us mnemonic as (phoneme, share of its time) pairs.

    Most mnemonics are one phoneme with the whole time; two-phone mnemonics
    split their time by the shares in the data file; dropped ones (``r-``,
    ``;``) give nothing. Unknown mnemonics lose their modifiers (``#``,
    ``2``, ``:``, ``-``) until a known one is left.

    >>> from_espeak("@L")
    (('AH', 0.35), ('L', 0.65))
    >>> from_espeak("r-")
    ()
    """
    return _espeak_cached(mnemonic)


@cache
def _espeak_cached(mnemonic: str) -> tuple[tuple[str, float], ...]:
    table = _table()["espeak"]
    known = table["map"]
    name = mnemonic
    while name not in known and len(name) > 1 and name[-1] in "#2:-3@5":
        name = name[:-1]
    if name not in known:
        raise PhonemeError(f"unknown espeak-ng mnemonic {mnemonic!r}")
    if name != mnemonic:
        log.warning("espeak-ng mnemonic %r not in the table; read as %r", mnemonic, name)
    phonemes = known[name]
    if len(phonemes) < 2:
        return tuple((p, 1.0) for p in phonemes)
    first = float(table["first_share"].get(name, 1.0 / len(phonemes)))
    rest = (1.0 - first) / (len(phonemes) - 1)
    return ((phonemes[0], first), *((p, rest) for p in phonemes[1:]))

