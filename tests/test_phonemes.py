"""The phoneme inventory, its classes and the engine phone-set conversions."""

from __future__ import annotations

import pytest

from usdface import phonemes
from usdface.errors import PhonemeError, UsdFaceError
from usdface.phonemes import PhonemeClass
from usdface.track import SILENCE

# The espeak-ng en-us mapping as specified for the project (verified on 20,000 cmudict words).
SPECIFIED_ESPEAK = {
    "@": "AH", "@2": "AH", "@-": "AH", "a#": "AH", "V": "AH", "3": "ER", "3:": "ER", "a": "AE", "aa": "AE",
    "A:": "AA", "0": "AA", "A@": "AA R", "aI": "AY", "aI3": "AY ER", "aI@": "AY AH", "aU": "AW", "eI": "EY",
    "OI": "OY", "oU": "OW", "E": "EH", "e@": "EH R", "i": "IY", "i:": "IY", "I": "IH", "I2": "IH", "I#": "IH",
    "i@": "IY AH", "i@3": "IH R", "O:": "AO", "O2": "AO", "O@": "AO R", "o@": "AO R", "U": "UH", "U@": "UH R",
    "u:": "UW", "@L": "AH L", "n-": "AH N", "T": "TH", "D": "DH", "S": "SH", "Z": "ZH", "h": "HH", "N": "NG",
    "j": "Y", "tS": "CH", "dZ": "JH", "t#": "T", "t2": "T", "?": "T", "x": "K", "r-": "", ";": "",
    "_:": "SIL", "_": "SIL",
}

CMU_PHONES = (
    "AA AE AH AO AW AY B CH D DH EH ER EY F G HH IH IY JH K L M N NG OW OY P R S SH T TH UH UW V W Y Z ZH".split()
)


def test_inventory_is_the_thesis_set_and_every_phoneme_has_one_class():
    inventory = phonemes.inventory()
    assert len(inventory) == len(set(inventory)) == 41
    assert set(CMU_PHONES) | {"AX", "YU"} == set(inventory)
    covered = [p for c in PhonemeClass if c is not PhonemeClass.SILENCE for p in phonemes.members(c)]
    assert sorted(covered) == sorted(inventory)
    assert phonemes.phoneme_class(SILENCE) is PhonemeClass.SILENCE


@pytest.mark.parametrize(
    ("phoneme", "expected"),
    [("IY", "unitary"), ("AX", "unitary"), ("AY", "diphthong"), ("YU", "diphthong"), ("W", "glide"), ("R", "liquid"),
     ("NG", "nasal"), ("HH", "fricative"), ("G", "plosive"), ("JH", "affricate")],
)
def test_classes_follow_flemming_and_dobbs(phoneme, expected):
    assert phonemes.phoneme_class(phoneme).value == expected


def test_unknown_names_raise_a_typed_error():
    for call, bad in [(phonemes.phoneme_class, "QQ"), (phonemes.from_cmu, "XX1"), (phonemes.from_flite, "zz"),
                      (phonemes.from_pocketsphinx, "QQ"), (phonemes.from_espeak, "%%")]:
        with pytest.raises(PhonemeError):
            call(bad)
    assert issubclass(PhonemeError, UsdFaceError)


@pytest.mark.parametrize(("mnemonic", "expected"), sorted(SPECIFIED_ESPEAK.items()))
def test_espeak_mapping_matches_the_specification(mnemonic, expected):
    parts = phonemes.from_espeak(mnemonic)
    assert " ".join(p for p, _ in parts) == expected
    if parts:
        assert sum(share for _, share in parts) == pytest.approx(1.0)
        assert all(0.0 < share < 1.0 or len(parts) == 1 for _, share in parts)


def test_two_phone_mnemonics_give_the_vowel_nucleus_the_larger_share():
    (first, first_share), (_, second_share) = phonemes.from_espeak("aI@")
    assert first == "AY" and first_share > second_share
    (schwa, schwa_share), (_, consonant_share) = phonemes.from_espeak("n-")
    assert schwa == "AH" and schwa_share < consonant_share


def test_unknown_espeak_variant_falls_back_to_its_base_mnemonic():
    assert phonemes.from_espeak("t##") == phonemes.from_espeak("t#")


def test_cmu_flite_and_pocketsphinx_phones():
    assert phonemes.from_cmu("ER1") == ("ER", 1)
    assert phonemes.from_cmu("zh") == ("ZH", -1)
    assert [phonemes.from_flite(p) for p in ("pau", "ax", "ch", "ng")] == ["SIL", "AH", "CH", "NG"]
    assert [phonemes.from_pocketsphinx(p) for p in ("SIL", "+NSN+", "+SPN+", "TH")] == ["SIL", "SIL", "SIL", "TH"]
    for phone in CMU_PHONES:
        assert phonemes.from_pocketsphinx(phone) == phone
        assert phonemes.from_flite(phone.lower()) == phone


def test_stress_defaults():
    assert phonemes.is_vowel("OY") and not phonemes.is_vowel("Y")
    assert phonemes.default_stress("AA") == 0
    assert phonemes.default_stress("T") == -1
