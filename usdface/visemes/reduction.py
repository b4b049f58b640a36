"""The reduction pass: Flemming–Dobbs rules for dropping and lengthening phonemes.

The thesis (sections 2.6–2.10, after Flemming & Dobbs 1999) describes four
reduction levels and left the third one manual. This module automates it:

========  ==============  ==========================================
level     viseme set      rules
========  ==============  ==========================================
1         fd16            map, merge repeats within a word
2         fd10            map, merge repeats within a word
3         fd10            2 + dropping rules + diphthong/glide lengthening
4         madsen4         3 with Madsen's four visemes
========  ==============  ==========================================

**How a chosen viseme set and a level combine** (:func:`resolve_reduction`):
the Flemming–Dobbs ladder fd16 → fd10 → madsen4 is ordered from fine to
coarse; for a set on the ladder the coarser of the chosen set and the level's
set is used (fd16 at level 2 gives fd10, fd10 at level 1 stays fd10, fd10 at
level 4 gives madsen4). Any other set (an industry set such as sapi22 or
rhubarb) is kept as chosen; levels 3 and 4 apply the rules to it.

**Dropping rules** (decided per phoneme, from the phoneme's class and its
immediate neighbours in the track, before visemes are merged):

1. never drop silence, a word's first phoneme, unitary vowels, diphthongs,
   glides, liquids or affricates (Flemming & Dobbs: "never dropped");
2. keep the bilabials M, B, P (``keep_bilabials``): a missing lip closure is
   the most visible lip-sync error, and every M/B/P gets a closed frame when
   baking. This is a deliberate departure from Flemming & Dobbs, who allow
   dropping plosives and nasals; set ``keep_bilabials=False`` for their rules;
3. drop the other plosives (P B T D K G: "never emphasized ... can be
   completely dropped");
4. drop a fricative shorter than ``short_fricative`` seconds when the next
   phoneme is a strong vowel (unitary or diphthong): the "vice" (quick V)
   versus "voluptuous" (slow V) case, decided by duration. The word-initial
   rule comes first, so the V of "vice" itself is kept; the rule drops e.g.
   the quick V of "advice";
5. drop a nasal between two vowels ("to smooth transitions").

**Lengthening** ("diphthongs take longer ... glides even more frames"): a
kept marker holding a diphthong or glide takes ``lengthen_share`` of the time
of each directly adjacent kept plosive marker, as long as the plosive keeps
at least ``min_plosive`` seconds. Both markers record the transfer in their
``reason``. (Dropped plosives give their time to their neighbours when
baking.)

The phoneme classes are those of the inventory, :mod:`usdface.phonemes`; an
IPA phone of another language takes its class from its articulatory features
(:func:`usdface.ipa.articulation_class`), so the rules hold in every language.

The thesis: Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis, DigiPen Institute of Technology, 2008.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from .. import ipa
from ..errors import VisemeSetError
from ..phonemes import PhonemeClass, is_canonical, phoneme_class
from ..track import PhonemeSegment

UNITARY, DIPHTHONG, GLIDE = PhonemeClass.UNITARY, PhonemeClass.DIPHTHONG, PhonemeClass.GLIDE
NASAL, FRICATIVE, PLOSIVE = PhonemeClass.NASAL, PhonemeClass.FRICATIVE, PhonemeClass.PLOSIVE
NEVER_DROPPED = frozenset({UNITARY, DIPHTHONG, GLIDE, PhonemeClass.LIQUID, PhonemeClass.AFFRICATE, PhonemeClass.SILENCE})
STRONG_VOWELS = frozenset({UNITARY, DIPHTHONG})
BILABIALS = frozenset({"M", "B", "P"})


def is_bilabial(phone: str) -> bool:
    """Whether the lips close for a canonical phoneme or an IPA phone (M B P, ɓ, mʲ, pf ...)."""
    return phone in BILABIALS or (not is_canonical(phone) and ipa.is_ipa_phone(phone) and ipa.features(phone).is_bilabial)


LADDER = ("fd16", "fd10", "madsen4")
LEVEL_SETS = {1: "fd16", 2: "fd10", 3: "fd10", 4: "madsen4"}


@dataclass(frozen=True)
class ReductionRules:
    """The tunable parts of the dropping and lengthening rules (seconds)."""

    short_fricative: float = 0.08
    keep_bilabials: bool = True
    lengthen_share: float = 0.5
    min_plosive: float = 0.04


@dataclass(frozen=True)
class Reduction:
    """What a (viseme set, level) pair resolves to."""

    viseme_set: str
    level: int
    apply_rules: bool


def resolve_reduction(viseme_set: str, level: int) -> Reduction:
    """The viseme set and rules a chosen set and reduction level give.

    >>> resolve_reduction("fd16", 3)
    Reduction(viseme_set='fd10', level=3, apply_rules=True)
    >>> resolve_reduction("sapi22", 4)
    Reduction(viseme_set='sapi22', level=4, apply_rules=True)
    """
    if level not in LEVEL_SETS:
        raise VisemeSetError(f"reduction level must be 1, 2, 3 or 4, not {level!r}")
    if viseme_set in LADDER:
        chosen = max(LADDER.index(viseme_set), LADDER.index(LEVEL_SETS[level]))
        viseme_set = LADDER[chosen]
    return Reduction(viseme_set, level, level >= 3)


def drop_decisions(segments: Sequence[PhonemeSegment], word_initial: Sequence[bool], rules: ReductionRules = ReductionRules()) -> list[str]:
    """For each segment, ``""`` to keep it or the reason it is dropped.

    ``word_initial[i]`` says whether segment ``i`` is the first phoneme of a
    word. Neighbours are the adjacent segments of the track (a silence is not
    a vowel).
    """
    classes = [phoneme_class(s.phoneme) for s in segments]
    reasons: list[str] = []
    for index, segment in enumerate(segments):
        kind = classes[index]
        before = classes[index - 1] if index > 0 else PhonemeClass.SILENCE
        after = classes[index + 1] if index + 1 < len(segments) else PhonemeClass.SILENCE
        reasons.append(_drop_reason(segment, kind, before, after, word_initial[index], rules))
    return reasons


def _drop_reason(segment: PhonemeSegment, kind: PhonemeClass, before: PhonemeClass, after: PhonemeClass, initial: bool, rules: ReductionRules) -> str:
    phoneme = segment.phoneme
    if kind in NEVER_DROPPED or initial or (rules.keep_bilabials and is_bilabial(phoneme)):
        return ""
    if kind == PLOSIVE:
        return f"plosive {phoneme} dropped: stops are not emphasised (Flemming-Dobbs rule 6)"
    if kind == FRICATIVE and segment.duration < rules.short_fricative and after in STRONG_VOWELS:
        return (
            f"fricative {phoneme} dropped: short ({segment.duration * 1000:.0f} ms < "
            f"{rules.short_fricative * 1000:.0f} ms) before a strong vowel (Flemming-Dobbs rule 5)"
        )
    if kind == NASAL and before in STRONG_VOWELS and after in STRONG_VOWELS:
        return f"nasal {phoneme} dropped: between two vowels (Flemming-Dobbs position rule 2)"
    return ""


def lengthening_transfers(classes: Sequence[frozenset[PhonemeClass]], durations: Sequence[float], kept: Sequence[bool], rules: ReductionRules = ReductionRules()) -> list[tuple[int, int, float]]:
    """``(from_marker, to_marker, seconds)`` moves that lengthen diphthongs and glides.

    ``classes[i]`` holds the classes of marker ``i``'s phonemes. A kept marker
    holding a diphthong or glide takes ``lengthen_share`` of each directly
    adjacent kept, purely plosive marker, leaving it at least ``min_plosive``.
    """
    transfers: list[tuple[int, int, float]] = []
    budget = list(durations)
    for index, kinds in enumerate(classes):
        if not kept[index] or not kinds & {DIPHTHONG, GLIDE}:
            continue
        for neighbour in (index - 1, index + 1):
            if 0 <= neighbour < len(classes) and kept[neighbour] and classes[neighbour] == {PLOSIVE}:
                seconds = min(rules.lengthen_share * durations[neighbour], budget[neighbour] - rules.min_plosive)
                if seconds > 1e-6:
                    budget[neighbour] -= seconds
                    transfers.append((neighbour, index, seconds))
    return transfers
