"""IPA phones: features from the chart, nearest English phonemes, visemes and classes in any language."""

from __future__ import annotations

import tomllib
from importlib import resources

import pytest

from usdface import ipa, phonemes
from usdface.errors import PhonemeError
from usdface.track import SILENCE, PhonemeSegment, PhonemeTrack
from usdface.visemes import markers_from_phonemes, viseme_set, viseme_sets
from usdface.visemes.reduction import is_bilabial


def _english_ipa() -> dict[str, str]:
    return tomllib.loads(ipa.DATA_FILE.read_text(encoding="utf-8"))["english"]


def test_the_chart_features_of_some_phones() -> None:
    front_rounded = ipa.features("y")
    assert (front_rounded.kind, front_rounded.rounded, front_rounded.backness, front_rounded.height) == ("vowel", True, 0.0, 1.0)
    nasal = ipa.features("ɑ̃")
    assert nasal.nasal and nasal.kind == "vowel" and not nasal.rounded
    uvular = ipa.features("ʁ")
    assert (uvular.place, uvular.manner, uvular.voiced) == ("uvular", "fricative", True)
    assert ipa.features("ts").manner == "affricate"
    assert ipa.features("aɪ").is_diphthong and not ipa.features("aː").is_diphthong
    assert ipa.features("aː").long and ipa.features("mʲ").segments[0].palatalized
    assert ipa.features("t̪").place == "dental"


def test_espeak_ng_ascii_letters_read_as_the_ipa_they_stand_for() -> None:
    assert ipa.normalise("ˈaː1") == "aː"
    assert ipa.normalise("tS") == "tʃ"
    assert ipa.features(ipa.normalise("N")).place == "velar"
    assert ipa.features("s.").place == "retroflex"  # espeak-ng's Mandarin retroflex, written with a dot


@pytest.mark.parametrize("phone", ["Ж", "qq!", "☺"])
def test_an_unknown_letter_is_an_error_that_names_it(phone: str) -> None:
    with pytest.raises(PhonemeError, match="unknown IPA letter"):
        ipa.features(phone)
    assert not ipa.is_ipa_phone(phone)


def test_arpabet_names_are_not_ipa_phones() -> None:
    assert not any(ipa.is_ipa_phone(p) for p in phonemes.inventory())


def test_english_phonemes_take_their_classes_from_their_features_too() -> None:
    """The feature route agrees with the inventory's hand-made classes for every English phoneme.

    Flemming and Dobbs count EY and OW as unitary vowels; IPA writes their
    slight glide (eɪ, oʊ), so features call them diphthongs.
    """
    for phoneme, written in _english_ipa().items():
        if phoneme in ("EY", "OW"):
            assert ipa.articulation_class(written) == "diphthong"
            continue
        assert ipa.articulation_class(written) == phonemes.phoneme_class(phoneme).value, (phoneme, written)


def test_english_phonemes_written_in_ipa_get_their_own_visemes_in_every_set() -> None:
    """The feature route and the published tables agree wherever the route may reach (UH is excluded from it)."""
    excluded = set(tomllib.loads(ipa.DATA_FILE.read_text(encoding="utf-8"))["nearest"]["excluded"])
    for name in viseme_sets():
        chosen = viseme_set(name)
        for phoneme, written in _english_ipa().items():
            if phoneme not in excluded:
                assert chosen.viseme_of(written) == chosen.viseme_of(phoneme), (name, phoneme, written)


@pytest.mark.parametrize(
    ("phone", "madsen4"),
    [("ɓ", "closed"), ("mʲ", "closed"), ("pf", "closed"), ("β", "closed"), ("ɱ", "FV"), ("ʋ", "FV"),
     ("y", "oval"), ("ø", "oval"), ("ʉ", "oval"), ("ɥ", "oval"), ("ʁ", "other"), ("ɨ", "other"), ("x", "other")],
)
def test_visemes_follow_the_lips_in_any_language(phone: str, madsen4: str) -> None:
    assert viseme_set("madsen4").viseme_of(phone) == madsen4


def test_bilabials_by_features() -> None:
    assert all(is_bilabial(p) for p in ("M", "B", "P", "m", "ɓ", "pʲ", "mː", "pf", "ʙ"))
    assert not any(is_bilabial(p) for p in ("F", "f", "ɱ", "w", "ɸ", "n", "AA"))


def test_the_english_mapping_is_the_published_tables_unchanged() -> None:
    """English phonemes driven through the markers get exactly the visemes each set's file lists."""
    timed = ["SIL", "HH", "AH", "L", "OW", "M", "AY", "B", "R", "AE", "D", "ER", "JH", "UH", "K", "SIL"]
    segments = tuple(PhonemeSegment(p, 0.1 * i, 0.1 * (i + 1), "" if p == SILENCE else "w", -1 if p == SILENCE else i // 4,
                                    phonemes.default_stress(p)) for i, p in enumerate(timed))
    track = PhonemeTrack(segments, 0.1 * len(timed), "tts")
    for name in viseme_sets():
        document = tomllib.loads((resources.files("usdface.visemes") / "data" / f"{name}.toml").read_text(encoding="utf-8"))
        table = {p: v for v, members in document["visemes"].items() for p in members}
        for marker in markers_from_phonemes(track, name, reduction=1):
            assert marker.viseme == table[marker.phonemes[0]], (name, marker)


def test_reduction_rules_work_on_feature_classes() -> None:
    """A French plosive is dropped at level 3 like an English one; its bilabial is kept."""
    spoken = [("SIL", -1), ("p", 0), ("a", 0), ("t", 0), ("a", 0), ("b", 1), ("ɔ̃", 1), ("SIL", -1)]
    segments = tuple(PhonemeSegment(p, 0.1 * i, 0.1 * (i + 1), "" if w < 0 else "mot", w, 0 if phonemes.is_vowel(p) else -1)
                     for i, (p, w) in enumerate(spoken))
    track = PhonemeTrack(segments, 0.8, "tts")
    reasons = {m.phonemes[0] + str(round(m.start, 1)): m.reduction for m in markers_from_phonemes(track, "fd16", reduction=3)}
    assert reasons["t0.3"] == "dropped"
    assert reasons["b0.5"] == "kept" and reasons["p0.1"] == "kept"
