"""The reduction pass and markers: documented counts, each rule, stable names."""

from __future__ import annotations

import pytest

from usdface.errors import EditError, PhonemeError, VisemeSetError
from usdface.track import PhonemeSegment, PhonemeTrack
from usdface.visemes import ReductionRules, VisemeMarker, markers_from_phonemes, resolve_reduction, viseme_set

# "Many boys need cold voluptuous advice", CMU pronunciations without stress.
SENTENCE = [
    ("many", "M EH N IY"),
    ("boys", "B OY Z"),
    ("need", "N IY D"),
    ("cold", "K OW L D"),
    ("voluptuous", "V AH L AH P CH UW AH S"),
    ("advice", "AH D V AY S"),
]
UNITARY = {"IY", "EH", "AH", "OW", "UW"}
DIPHTHONGS = {"OY", "AY"}


def sentence_track() -> PhonemeTrack:
    """Unitary vowels 0.10 s, diphthongs 0.15 s, consonants 0.06 s, the last S of "voluptuous" 0.12 s."""
    segments, time = [], 0.2
    for word_index, (word, pronunciation) in enumerate(SENTENCE):
        phonemes = pronunciation.split()
        for position, phoneme in enumerate(phonemes):
            length = 0.10 if phoneme in UNITARY else 0.15 if phoneme in DIPHTHONGS else 0.06
            if word == "voluptuous" and position == len(phonemes) - 1:
                length = 0.12
            segments.append(PhonemeSegment(phoneme, time, time + length, word, word_index))
            time += length
    return PhonemeTrack(tuple(segments), time + 0.2, "manual", transcript="Many boys need cold voluptuous advice")


def track_of(*words: tuple[str, list[tuple[str, float]]]) -> PhonemeTrack:
    segments, time = [], 0.0
    for index, (word, phones) in enumerate(words):
        for phoneme, length in phones:
            segments.append(PhonemeSegment(phoneme, time, time + length, word, index))
            time += length
    return PhonemeTrack(tuple(segments), time, "manual")


def by_name(markers: list[VisemeMarker]) -> dict[str, VisemeMarker]:
    return {m.name: m for m in markers}


@pytest.fixture(scope="module")
def track() -> PhonemeTrack:
    return sentence_track()


@pytest.mark.parametrize(
    "level, set_name, total, dropped, merged",
    [(1, "fd16", 29, 0, 1), (2, "fd10", 27, 0, 3), (3, "fd10", 28, 5, 2), (4, "madsen4", 25, 5, 4)],
)
def test_documented_counts_per_level(track, level, set_name, total, dropped, merged):
    markers = markers_from_phonemes(track, "fd16", level)
    assert len(markers) == total
    assert sum(m.reduction == "dropped" for m in markers) == dropped
    assert sum(m.reduction == "merged" for m in markers) == merged
    assert {m.viseme for m in markers} <= set(viseme_set(set_name).visemes)


def test_level_three_drops_exactly_the_rule_cases(track):
    markers = by_name(markers_from_phonemes(track, "fd16", 3))
    dropped = {name: m.phonemes for name, m in markers.items() if m.reduction == "dropped"}
    # N of "many" (between EH and IY), D of need/cold/advice, quick V of "advice" before AY.
    assert dropped == {"w000_p02": ("N",), "w002_p02": ("D",), "w003_p03": ("D",), "w005_p01": ("D",), "w005_p02": ("V",)}
    assert "between two vowels" in markers["w000_p02"].reason
    assert "plosive D" in markers["w002_p02"].reason
    assert "short" in markers["w005_p02"].reason and "strong vowel" in markers["w005_p02"].reason
    # Kept: word-initial V of "voluptuous", bilabial P, affricate CH, the long final S.
    assert markers["w004_p00"].reduction == "kept" and markers["w004_p04"].phonemes == ("P",)
    assert markers["w004_p05"].reduction == "kept" and markers["w004_p07"].phonemes == ("AH", "S")


def test_merged_markers_cover_their_phonemes_and_say_why(track):
    fd16 = by_name(markers_from_phonemes(track, "fd16", 1))
    cold = fd16["w003_p02"]
    assert cold.reduction == "merged" and cold.phonemes == ("L", "D") and cold.viseme == "LTD"
    assert cold.duration == pytest.approx(0.12) and "w003_p03" in cold.reason
    assert "w003_p03" not in fd16


def test_markers_tile_the_track_in_order(track):
    for level in (1, 2, 3, 4):
        markers = markers_from_phonemes(track, "fd16", level)
        assert markers[0].start == 0.0 and markers[-1].end == pytest.approx(track.duration)
        for previous, marker in zip(markers, markers[1:]):
            assert marker.start == pytest.approx(previous.end)
        assert markers[0].name == "sil_start" and markers[-1].name == "sil_w005"


def test_diphthongs_are_lengthened_from_neighbouring_plosives(track):
    rules = ReductionRules()
    markers = by_name(markers_from_phonemes(track, "fd16", 3, rules))
    boy, b = markers["w001_p01"], markers["w001_p00"]
    taken = min(rules.lengthen_share * 0.06, 0.06 - rules.min_plosive)
    assert boy.duration == pytest.approx(0.15 + taken) and b.duration == pytest.approx(0.06 - taken)
    assert boy.start == pytest.approx(b.end)
    assert "lengthened" in boy.reason and "w001_p00" in boy.reason and "shortened" in b.reason
    # Levels 1-2 leave the timing alone.
    assert by_name(markers_from_phonemes(track, "fd16", 2))["w001_p01"].duration == pytest.approx(0.15)


def test_vice_versus_voluptuous_fricative_rule_uses_duration():
    def advice(v_length: float) -> VisemeMarker:
        markers = markers_from_phonemes(track_of(("advice", [("AH", 0.1), ("D", 0.05), ("V", v_length), ("AY", 0.15), ("S", 0.1)])), reduction=3)
        return by_name(markers)["w000_p02"]

    assert advice(0.05).reduction == "dropped"
    assert advice(0.15).reduction == "kept"
    vice = markers_from_phonemes(track_of(("vice", [("V", 0.04), ("AY", 0.15), ("S", 0.1)])), reduction=3)
    assert by_name(vice)["w000_p00"].reduction == "kept"  # word-initial: never dropped


def test_bilabials_are_kept_unless_the_rules_say_otherwise():
    amount = track_of(("amount", [("AH", 0.1), ("M", 0.06), ("AW", 0.15), ("N", 0.06), ("T", 0.05)]))
    kept = by_name(markers_from_phonemes(amount, reduction=3))
    assert kept["w000_p01"].reduction == "kept"
    pure = by_name(markers_from_phonemes(amount, reduction=3, rules=ReductionRules(keep_bilabials=False)))
    assert pure["w000_p01"].reduction == "dropped" and "nasal M" in pure["w000_p01"].reason
    assert pure["w000_p04"].reduction == "dropped"  # final T: a plosive


def test_how_viseme_set_and_level_combine():
    assert resolve_reduction("fd16", 1).viseme_set == "fd16"
    assert resolve_reduction("fd16", 2).viseme_set == "fd10" and not resolve_reduction("fd16", 2).apply_rules
    assert resolve_reduction("fd10", 1).viseme_set == "fd10"
    assert resolve_reduction("fd10", 4).viseme_set == "madsen4"
    assert resolve_reduction("madsen4", 2).viseme_set == "madsen4"
    sapi = resolve_reduction("sapi22", 3)
    assert sapi.viseme_set == "sapi22" and sapi.apply_rules
    with pytest.raises(VisemeSetError, match="reduction level"):
        resolve_reduction("fd16", 5)


def test_industry_set_with_rules(track):
    markers = markers_from_phonemes(track, "rhubarb", 3)
    assert sum(m.reduction == "dropped" for m in markers) == 5
    assert {m.viseme for m in markers} <= set("ABCDEFGHX")
    assert by_name(markers)["w000_p00"].viseme == "A"


def test_names_are_stable_identifiers_and_unique(track):
    first = markers_from_phonemes(track, "fd16", 3)
    again = markers_from_phonemes(sentence_track(), "fd16", 3)
    assert [m.name for m in first] == [m.name for m in again]
    assert first == again
    assert len({m.name for m in first}) == len(first)
    assert all(m.name.isidentifier() for m in first)


def test_tracks_without_words_and_with_gaps():
    segments = (PhonemeSegment("HH", 0.1, 0.15), PhonemeSegment("AY", 0.15, 0.35), PhonemeSegment("SIL", 0.35, 0.5), PhonemeSegment("SIL", 0.5, 0.6), PhonemeSegment("M", 0.7, 0.8))
    markers = markers_from_phonemes(PhonemeTrack(segments, 1.0, "recognition"), "fd16", 1)
    assert [m.name for m in markers] == ["sil_start", "ph0001", "ph0002", "sil_ph0002", "ph0004", "sil_ph0004"]
    assert [m.viseme for m in markers] == ["sil", "EH", "EH", "sil", "MBP", "sil"]
    assert markers[3].duration == pytest.approx(0.35)  # SIL SIL and the gap before M: one silence


def test_unknown_phonemes_and_bad_markers_raise():
    for level in (1, 3):
        with pytest.raises(PhonemeError, match="unknown phoneme 'QQ'"):
            markers_from_phonemes(track_of(("x", [("QQ", 0.1)])), reduction=level)
    with pytest.raises(EditError, match="not a valid prim identifier"):
        VisemeMarker("3bad", "AA", 0.0, 0.1)
    with pytest.raises(EditError, match="duration"):
        VisemeMarker("m", "AA", 0.0, -0.1)
    with pytest.raises(EditError, match="reduction"):
        VisemeMarker("m", "AA", 0.0, 0.1, reduction="lost")


def test_marker_records_for_listing(track):
    record = by_name(markers_from_phonemes(track, "fd16", 1))["w004_p07"].to_record()
    assert record["phoneme"] == "AH" and record["word"] == "voluptuous" and record["name"] == "w004_p07"
    assert {"viseme", "start", "duration", "reduction", "reason", "intensity"} <= set(record)
