"""Viseme markers: the editable events of a viseme track, made from a PhonemeTrack.

:func:`markers_from_phonemes` maps each timed phoneme to a viseme of the
chosen set, applies the reduction level (see :mod:`usdface.visemes.reduction`
for the rules and for how ``viseme_set`` and ``reduction`` combine), and
returns one :class:`VisemeMarker` per event, silences included (each with
its first phoneme's confidence):

- consecutive kept phonemes of one word with the same viseme become one
  marker (``reduction="merged"``, the phonemes in ``phonemes``, the reason
  saying what was merged); merging never crosses a dropped marker;
- at levels 3–4 dropped phonemes stay in the list as ``reduction="dropped"``
  markers with a reason, so a person can see and undo them; baking skips
  them and gives their time to the neighbouring markers;
- gaps in the track become silence markers (the set's rest viseme).

Marker names are stable for the same line: ``w{word:03d}_p{position:02d}``
from the word index and the position of the marker's first phoneme in the
word (``w003_p01``); phonemes without a word (phone recognition) are
``ph{index:04d}`` by their index in the track; a silence is named after the
speech before it (``sil_w003``, ``sil_ph0012``) or ``sil_start``.

Counts for the test sentence "Many boys need cold voluptuous advice" (CMU
pronunciations; unitary vowels 0.10 s, diphthongs 0.15 s, consonants
0.06 s, the final S of "voluptuous" 0.12 s; silence before and after):

=====  ========  =======  =======  ======
level  set       markers  dropped  merged
=====  ========  =======  =======  ======
1      fd16      29       0        1
2      fd10      27       0        3
3      fd10      28       5        2
4      madsen4   25       5        4
=====  ========  =======  =======  ======

At level 1 only L D of "cold" share a viseme (LTD). Level 2 also merges the
final AH S of "voluptuous" and AY S of "advice" (EHSZ). Level 3 drops N of
"many" (nasal between vowels), the D of "need", "cold" and "advice"
(plosives) and the quick V of "advice" (short fricative before AY); the S of
"voluptuous" is long and stays, and L D of "cold" no longer merge. Level 4
also merges N IY of "need" and AH L AH of "voluptuous" (Madsen's "other").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from typing import Literal

from ..errors import EditError
from ..phonemes import phoneme_class
from ..track import SILENCE, PhonemeSegment, PhonemeTrack, fill_silence
from . import sets
from .reduction import ReductionRules, drop_decisions, lengthening_transfers, resolve_reduction
from .sets import IDENTIFIER

ReductionState = Literal["kept", "dropped", "merged", "inserted"]
REDUCTION_STATES = ("kept", "dropped", "merged", "inserted")


@dataclass(frozen=True)
class VisemeMarker:
    """One viseme event from ``start`` for ``duration`` seconds.

    ``confidence`` is how sure the aligner is of the start (its first
    phoneme's :attr:`~usdface.track.PhonemeSegment.confidence`; 1 for
    synthesised speech and for markers a person made).
    """

    name: str
    viseme: str
    start: float
    duration: float
    phonemes: tuple[str, ...] = ()
    word: str = ""
    word_index: int = -1
    intensity: float = 1.0
    reduction: ReductionState = "kept"
    reason: str = ""
    confidence: float = 1.0

    def __post_init__(self) -> None:
        if not IDENTIFIER.match(self.name):
            raise EditError(f"marker name {self.name!r} is not a valid prim identifier")
        if not (math.isfinite(self.start) and math.isfinite(self.duration) and self.duration >= 0.0):
            raise EditError(f"marker {self.name}: start {self.start} and duration {self.duration} must be finite, duration >= 0")
        if not (math.isfinite(self.intensity) and self.intensity >= 0.0):
            raise EditError(f"marker {self.name}: intensity {self.intensity} must be finite and >= 0")
        if not (math.isfinite(self.confidence) and 0.0 <= self.confidence <= 1.0):
            raise EditError(f"marker {self.name}: confidence {self.confidence} must be within 0..1")
        if self.reduction not in REDUCTION_STATES:
            raise EditError(f"marker {self.name}: reduction {self.reduction!r} is not one of {', '.join(REDUCTION_STATES)}")

    @property
    def end(self) -> float:
        return self.start + self.duration

    @property
    def is_dropped(self) -> bool:
        return self.reduction == "dropped"

    @property
    def takes_room(self) -> bool:
        """Shown on the track: not dropped and held for some time (what a bake shows and an edit must not overlap)."""
        return not self.is_dropped and self.duration > 0

    def to_record(self) -> dict[str, object]:
        """A plain dict (JSON/TSV form); ``phoneme`` joins the phonemes with spaces."""
        record = asdict(self)
        record["phonemes"] = list(self.phonemes)
        record["phoneme"] = " ".join(self.phonemes)
        return record


def markers_from_phonemes(
    track: PhonemeTrack,
    viseme_set: str = "fd16",
    reduction: int = 1,
    rules: ReductionRules = ReductionRules(),
) -> list[VisemeMarker]:
    """The viseme markers of ``track`` for a viseme set and reduction level (1–4), in time order.

    ``viseme_set`` and ``reduction`` combine as :func:`~usdface.visemes.reduction.resolve_reduction`
    says: fd16 at level 3 gives fd10 markers, an industry set keeps its visemes.
    """
    resolved = resolve_reduction(viseme_set, reduction)
    chosen = sets.viseme_set(resolved.viseme_set)
    segments = _merged_silences(fill_silence(track.segments, track.duration))
    for segment in segments:
        phoneme_class(segment.phoneme)  # a PhonemeError names an unknown phoneme
    positions = _word_positions(segments)
    names = _names(segments, positions)
    initial = [s.word_index >= 0 and p == 0 for s, p in zip(segments, positions)]
    dropped = drop_decisions(segments, initial, rules) if resolved.apply_rules else [""] * len(segments)
    markers = [
        VisemeMarker(
            name=name,
            viseme=chosen.viseme_of(s.phoneme),
            start=s.start,
            duration=s.duration,
            phonemes=(s.phoneme,),
            word=s.word,
            word_index=s.word_index,
            reduction="dropped" if reason else "kept",
            reason=reason,
            confidence=s.confidence,
        )
        for s, name, reason in zip(segments, names, dropped)
    ]
    markers = _merge_repeats(markers, chosen.rest)
    if resolved.apply_rules:
        markers = _lengthen(markers, rules)
    return markers


def _merged_silences(segments: Sequence[PhonemeSegment]) -> list[PhonemeSegment]:
    merged: list[PhonemeSegment] = []
    for segment in segments:
        if segment.phoneme == SILENCE and merged and merged[-1].phoneme == SILENCE:
            merged[-1] = replace(merged[-1], end=segment.end)
        elif segment.phoneme == SILENCE:
            merged.append(replace(segment, word="", word_index=-1))
        else:
            merged.append(segment)
    return merged


def _word_positions(segments: Sequence[PhonemeSegment]) -> list[int]:
    counts: dict[int, int] = {}
    positions = []
    for segment in segments:
        if segment.phoneme == SILENCE or segment.word_index < 0:
            positions.append(-1)
            continue
        positions.append(counts.get(segment.word_index, 0))
        counts[segment.word_index] = positions[-1] + 1
    return positions


def _names(segments: Sequence[PhonemeSegment], positions: Sequence[int]) -> list[str]:
    names: list[str] = []
    anchor = "start"
    for index, (segment, position) in enumerate(zip(segments, positions)):
        if segment.phoneme == SILENCE:
            names.append(f"sil_{anchor}")
        elif segment.word_index >= 0:
            names.append(f"w{segment.word_index:03d}_p{position:02d}")
            anchor = f"w{segment.word_index:03d}"
        else:
            names.append(f"ph{index:04d}")
            anchor = names[-1]
    seen: dict[str, int] = {}
    unique = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        unique.append(name if seen[name] == 1 else f"{name}_{seen[name]}")
    return unique


def _merge_repeats(markers: list[VisemeMarker], rest: str) -> list[VisemeMarker]:
    merged: list[VisemeMarker] = []
    for marker in markers:
        previous = merged[-1] if merged else None
        if (
            previous is not None
            and not previous.is_dropped
            and not marker.is_dropped
            and marker.viseme == previous.viseme != rest
            and marker.word_index == previous.word_index >= 0
        ):
            phonemes = previous.phonemes + marker.phonemes
            merged[-1] = replace(
                previous,
                duration=marker.end - previous.start,
                phonemes=phonemes,
                reduction="merged",
                reason=f"merged {' '.join(phonemes)}: one {marker.viseme} viseme within the word (through {marker.name})",
            )
        else:
            merged.append(marker)
    return merged


def _lengthen(markers: list[VisemeMarker], rules: ReductionRules) -> list[VisemeMarker]:
    classes = [frozenset(phoneme_class(p) for p in m.phonemes) for m in markers]
    transfers = lengthening_transfers(classes, [m.duration for m in markers], [not m.is_dropped for m in markers], rules)
    result = list(markers)
    for donor, taker, seconds in transfers:
        giver, receiver = result[donor], result[taker]
        note = f"{seconds * 1000:.0f} ms"
        if donor < taker:
            giver = replace(giver, duration=giver.duration - seconds)
            receiver = replace(receiver, start=receiver.start - seconds, duration=receiver.duration + seconds)
        else:
            giver = replace(giver, start=giver.start + seconds, duration=giver.duration - seconds)
            receiver = replace(receiver, duration=receiver.duration + seconds)
        result[donor] = replace(giver, reason=_joined(giver.reason, f"shortened by {note} for {receiver.name} (diphthong/glide)"))
        result[taker] = replace(receiver, reason=_joined(receiver.reason, f"lengthened by {note} from plosive {giver.name}"))
    return result


def _joined(first: str, second: str) -> str:
    return f"{first}; {second}" if first else second
