"""Viseme sets as data: the thesis's fd16 table, coverage, conversion, bad files."""

from __future__ import annotations

import pytest

from usdface.errors import VisemeSetError
from usdface.phonemes import inventory
from usdface.track import SILENCE
from usdface.visemes import convert, load_viseme_set, register_viseme_set, viseme_set, viseme_sets

CANONICAL_PHONEMES = (*inventory(), SILENCE)

# The thesis's Fig. 2.2 "Visual Phoneme" numbers, read from the thesis (AN = NG,
# H = HH, J = JH; P groups with B and M), with the fd16 names of the contract.
THESIS_FIG_2_2 = {
    1: ("IY", ["IY"]),
    2: ("EH", ["IH", "EY", "EH", "AE", "AH", "AY", "AW", "NG", "HH"]),
    3: ("AA", ["AA", "AO"]),
    4: ("OW", ["OW", "UW", "AX", "OY", "YU", "W"]),
    5: ("ER", ["UH", "ER"]),
    6: ("Y", ["Y"]),
    7: ("LTD", ["L", "T", "D"]),
    8: ("R", ["R"]),
    9: ("MBP", ["M", "B", "P"]),
    10: ("N", ["N"]),
    11: ("FV", ["F", "V"]),
    12: ("TH", ["TH", "DH"]),
    13: ("SZ", ["S", "Z"]),
    14: ("SH", ["SH", "ZH", "CH"]),
    15: ("KG", ["K", "G"]),
    16: ("J", ["JH"]),
}


def test_fd16_reproduces_the_thesis_table_exactly():
    fd16 = viseme_set("fd16")
    expected = {p: name for name, phonemes in THESIS_FIG_2_2.values() for p in phonemes}
    expected["SIL"] = "sil"
    assert dict(fd16.phoneme_to_viseme) == expected
    assert fd16.visemes == tuple(name for name, _ in THESIS_FIG_2_2.values()) + ("sil",)
    assert {fd16.native[name]: name for name, _ in THESIS_FIG_2_2.values()} == {str(n): v[0] for n, v in THESIS_FIG_2_2.items()}
    assert fd16.rest == "sil" and fd16.closed == "MBP"


def test_registry_lists_every_builtin_set_with_the_expected_sizes():
    assert viseme_sets()[:8] == ("fd16", "fd10", "madsen4", "sapi22", "oculus15", "polly", "preston_blair", "rhubarb")
    sizes = {name: len(viseme_set(name).visemes) for name in viseme_sets()[:8]}
    # rest included: 16+1, 10+1, 4+1, SAPI ids 0-21, OVRLipSync 15 (sil included),
    # Polly en-US 16 + sil, Preston Blair 10 (rest included), Rhubarb A-H + X.
    assert sizes == {"fd16": 17, "fd10": 11, "madsen4": 5, "sapi22": 22, "oculus15": 15, "polly": 17, "preston_blair": 10, "rhubarb": 9}


@pytest.mark.parametrize("name", ["fd16", "fd10", "madsen4", "sapi22", "oculus15", "polly", "preston_blair", "rhubarb"])
def test_every_set_maps_the_whole_inventory_and_has_provenance(name):
    chosen = viseme_set(name)
    assert set(chosen.phoneme_to_viseme) == set(CANONICAL_PHONEMES)
    assert set(chosen.phoneme_to_viseme.values()) == set(chosen.visemes)
    assert chosen.phoneme_to_viseme["SIL"] == chosen.rest
    assert chosen.representative_fd16[chosen.rest] == "sil"
    assert chosen.representative_fd16[chosen.closed] == "MBP"
    assert set(chosen.representative_fd16.values()) <= set(viseme_set("fd16").visemes)
    assert len(chosen.provenance) > 20
    assert all(v.isidentifier() for v in chosen.visemes)


@pytest.mark.parametrize("coarse", ["fd10", "madsen4"])
def test_reductions_merge_whole_fd16_groups(coarse):
    fd16, target = viseme_set("fd16"), viseme_set(coarse)
    for phoneme, viseme in fd16.phoneme_to_viseme.items():
        assert convert(viseme, "fd16", coarse) == target.phoneme_to_viseme[phoneme]


def test_madsen4_follows_the_thesis_description():
    madsen = viseme_set("madsen4")
    assert [madsen.phoneme_to_viseme[p] for p in ("B", "M", "P", "OW", "W", "F", "V", "AA", "S")] == [
        "closed", "closed", "closed", "oval", "oval", "FV", "FV", "other", "other",
    ]


def test_sapi_ids_and_the_21_to_16_conversion():
    sapi = viseme_set("sapi22")
    # SPVISEMES reference: 21 = p b m, 18 = f v, 2 = aa, 19 = d t n, 0 = silence.
    assert [sapi.phoneme_to_viseme[p] for p in ("P", "B", "M", "F", "AA", "T", "N", "SIL")] == [
        "sapi21", "sapi21", "sapi21", "sapi18", "sapi02", "sapi19", "sapi19", "sapi00",
    ]
    assert sapi.from_native("21") == "sapi21" and sapi.from_native("0") == "sapi00"
    assert [convert(v, "sapi22", "fd16") for v in ("sapi21", "sapi18", "sapi02", "sapi00")] == ["MBP", "FV", "AA", "sil"]
    assert len({convert(v, "sapi22", "fd16") for v in sapi.visemes}) <= 16 + 1


def test_conversion_between_industry_sets_votes_by_phoneme():
    # Polly's "p" is P B M -> Rhubarb A for all three; Polly's "t" (T D N L) -> Rhubarb B by 3 of 4.
    assert convert("p", "polly", "rhubarb") == "A"
    assert convert("t", "polly", "rhubarb") == "B"
    assert convert("schwa", "polly", "polly") == "schwa"
    assert convert("X", "rhubarb", "preston_blair") == "rest"
    assert viseme_set("polly").from_native("@") == "schwa"


def test_unknown_names_raise_typed_errors():
    with pytest.raises(VisemeSetError, match="unknown viseme set 'klingon'"):
        viseme_set("klingon")
    with pytest.raises(VisemeSetError, match="unknown viseme 'ZZ'"):
        convert("ZZ", "fd16", "fd10")
    with pytest.raises(VisemeSetError, match="unknown viseme"):
        viseme_set("fd16").phonemes_of("closed")


def test_a_broken_set_file_is_refused_with_the_reason(tmp_path):
    good = "\n".join(
        [
            'name = "tiny"',
            'rest = "sil"',
            "[visemes]",
            'closed = ["M", "B", "P"]',
            "other = [" + ", ".join(f'"{p}"' for p in CANONICAL_PHONEMES if p not in ("M", "B", "P", "SIL")) + "]",
            'sil = ["SIL"]',
            "[representative_fd16]",
            'closed = "MBP"',
            'other = "EH"',
            'sil = "sil"',
        ]
    )
    path = tmp_path / "tiny.toml"
    path.write_text(good)
    assert register_viseme_set(path) == "tiny"
    assert viseme_set("tiny").phoneme_to_viseme["AA"] == "other" and "tiny" in viseme_sets()

    path.write_text(good.replace('"M", "B", "P"', '"M", "B"'))
    with pytest.raises(VisemeSetError, match="phonemes without a viseme: P"):
        load_viseme_set(path)
    path.write_text(good.replace('other = "EH"', 'other = "XX"'))
    with pytest.raises(VisemeSetError, match="not fd16 visemes: XX"):
        load_viseme_set(path)
    path.write_text(good.replace("[visemes]", "[visemes\n"))
    with pytest.raises(VisemeSetError, match="cannot read viseme set"):
        load_viseme_set(path)
    path.write_text(good.replace('closed = ["M", "B", "P"]', 'closed = ["M", "B", "P", "AA"]'))
    with pytest.raises(VisemeSetError, match="AA maps to both"):
        load_viseme_set(path)
