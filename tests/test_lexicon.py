"""Pronunciation lexicons: parsing, adding entries, espeak-ng speaking them, the aligners using them, the CLI verbs."""

from __future__ import annotations

import os

import pytest
from typer.testing import CliRunner

from usdface import ipa
from usdface.cli import run
from usdface.cli.lexicon import lexicon_app
from usdface.errors import InputFileError, OptionError, PhonemeError
from usdface.phonemes import is_vowel
from usdface.speech import phonemes_for_audio, synthesize
from usdface.speech.align import pronunciation_lists
from usdface.speech.lexicon import Lexicon, add_entry, data, parse_lexicon, parse_pronunciation, read_lexicon

ZYXTHOR = ("Z", "IH1", "K", "S", "TH", "AO0", "R")
LINE = "Hello Zyxthor, come here."


def _word(track, word: str) -> list[tuple[str, int]]:
    return [(s.phoneme, s.stress) for s in track.segments if s.word == word]


# -- parsing -------------------------------------------------------------------------------------
def test_lines_comments_and_alternates():
    lexicon = parse_lexicon(
        ";;; invented names\n"
        "\n"
        "ZYXTHOR  Z IH1 K S TH AO0 R\n"
        "zyxthor(3)  z ay1 k s th er0   # the lower-case line and its phones are read as upper case\n"
        "ZYXTHOR(2)  Z IH1 K S T AO0 R\n"
        "O'BRIEN  OW0 B R AY1 AX0 N\n"
    )
    assert lexicon.language == "en-us" and lexicon.english and len(lexicon) == 2
    assert lexicon.lookup("Zyxthor") == (ZYXTHOR, ("Z", "IH1", "K", "S", "T", "AO0", "R"), ("Z", "AY1", "K", "S", "TH", "ER0"))
    assert lexicon.lookup("o'brien") == (("OW0", "B", "R", "AY1", "AX0", "N"),)
    assert lexicon.lookup("hello") == () and "hello" not in lexicon and "ZYXTHOR" in lexicon
    assert lexicon.text(["o'brien"]) == "O'BRIEN  OW0 B R AY1 AX0 N\n"
    assert parse_lexicon(lexicon.text()) == lexicon  # what a shot records reads back the same


@pytest.mark.parametrize(("line", "error", "message"), [
    ("ZYXTHOR", InputFileError, r"names.dict:2: 'ZYXTHOR' has no pronunciation"),
    ("TWO WORDS  T UW1", PhonemeError, r"names.dict:2: unknown ARPAbet phoneme 'WORDS'"),
    ("TWO-WORDS  T UW1", InputFileError, r"names.dict:2: 'TWO-WORDS' is not one word"),
    ("ZYXTHOR  Z Q R", PhonemeError, r"names.dict:2: unknown ARPAbet phoneme 'Q'"),
    ("ZYXTHOR  Z1 IH K", PhonemeError, r"names.dict:2: 'Z1': only a vowel takes a stress digit"),
    ("ZYXTHOR  Z IH3 K", PhonemeError, r"only 0, 1 or 2"),
])
def test_bad_lines_name_the_file_and_line(tmp_path, line, error, message):
    path = tmp_path / "names.dict"
    path.write_text(f";;; a comment\n{line}\n", encoding="utf-8")
    with pytest.raises(error, match=message):
        read_lexicon(path)


def test_ipa_pronunciations():
    assert parse_pronunciation("ʒeʁaʁ", "fr") == ("ʒ", "e", "ʁ", "a", "ʁ")
    assert parse_pronunciation("ʁ ɔ̃", "fr") == parse_pronunciation("ʁɔ̃", "fr") == ("ʁ", "ɔ̃")
    assert parse_pronunciation("t͡saɪ", "de") == ("t͡s", "a", "ɪ")  # a tie bar joins; one string splits letter by letter
    assert parse_pronunciation("ts aɪ", "de") == ("ts", "aɪ")  # spaces keep an affricate or a diphthong whole
    with pytest.raises(PhonemeError, match="unknown IPA letter '☃'"):
        parse_pronunciation("ʒ☃", "fr")
    with pytest.raises(PhonemeError, match="no phones"):
        parse_pronunciation("  ", "fr")
    french = parse_lexicon("Gérard  ʒ e ʁ a ʁ\n", language="fr")
    assert french.lookup("GÉRARD") == (("ʒ", "e", "ʁ", "a", "ʁ"),) and not french.english
    assert french.text() == "gérard  ʒ e ʁ a ʁ\n"


def test_missing_or_unreadable_file(tmp_path):
    with pytest.raises(InputFileError, match="no lexicon file"):
        read_lexicon(tmp_path / "absent.dict")
    (tmp_path / "latin1.dict").write_bytes("G\xc9RARD  JH EH1 R AA0 R\n".encode("latin-1"))
    with pytest.raises(InputFileError, match="cannot read the lexicon"):
        read_lexicon(tmp_path / "latin1.dict")


# -- adding entries ------------------------------------------------------------------------------
def test_add_entry_creates_then_replaces_keeping_other_lines(tmp_path):
    path = tmp_path / "project" / "lexicon.dict"
    path.parent.mkdir()
    written = add_entry(path, "Zyxthor", "Z IH1 K S TH ER0")
    assert written.lookup("zyxthor") == (("Z", "IH1", "K", "S", "TH", "ER0"),)
    first = path.read_text(encoding="utf-8")
    assert first.startswith(";;; ") and first.endswith("ZYXTHOR  Z IH1 K S TH ER0\n")
    path.write_text(first + "ZYXTHOR(2)  Z AY1 K S TH ER0\n;;; keep me\nKLAATU  K L AA1 T UW0\n", encoding="utf-8")
    replaced = add_entry(path, "ZYXTHOR", ["Z", "IH1", "K", "S", "TH", "AO0", "R"])
    assert replaced.lookup("Zyxthor") == (ZYXTHOR,) and replaced.lookup("klaatu") == (("K", "L", "AA1", "T", "UW0"),)
    assert path.read_text(encoding="utf-8").splitlines()[1:] == ["ZYXTHOR  Z IH1 K S TH AO0 R", ";;; keep me", "KLAATU  K L AA1 T UW0"]
    assert read_lexicon(path) == replaced
    assert sorted(os.listdir(path.parent)) == ["lexicon.dict"]  # written atomically: no temporary file left


def test_add_entry_refuses_and_leaves_the_file(tmp_path):
    path = tmp_path / "lexicon.dict"
    add_entry(path, "Klaatu", "K L AA1 T UW0")
    before = path.read_bytes()
    with pytest.raises(PhonemeError, match="'Q'"):
        add_entry(path, "Zyxthor", "Z Q")
    with pytest.raises(InputFileError, match="not one word"):
        add_entry(path, "two words", "T UW1")
    assert path.read_bytes() == before
    path.write_bytes(before + b"BROKEN\n")
    with pytest.raises(InputFileError, match="lexicon.dict:3"):
        add_entry(path, "Zyxthor", "Z IH1 K S TH AO0 R")
    french = add_entry(tmp_path / "fr.dict", "Gérard", "ʒeʁaʁ", language="fr")
    assert french.lookup("gérard") == (("ʒ", "e", "ʁ", "a", "ʁ"),)
    latin1 = tmp_path / "latin1.dict"
    latin1.write_bytes("GÉRARD  ZH EY0 R AA1 R D\n".encode("latin-1"))
    with pytest.raises(InputFileError, match="cannot read"):
        add_entry(latin1, "Zyxthor", "Z IH1 K S TH AO0 R")
    assert run(["lexicon", "add", "Zyxthor", "Z", "IH1", "--lexicon", str(latin1)]) == 66


def test_a_tab_separates_a_word_from_its_phones():
    assert parse_lexicon("ZYXTHOR\tZ IH1 K S TH AO0 R\n").lookup("zyxthor") == (ZYXTHOR,)


# -- espeak-ng speaks it, the aligner uses it ----------------------------------------------------
@pytest.fixture(scope="module")
def spoken(tmp_path_factory):
    """``LINE`` spoken with and without the lexicon: (lexicon, its track, the plain track)."""
    folder = tmp_path_factory.mktemp("zyxthor")
    lexicon = parse_lexicon("ZYXTHOR  " + " ".join(ZYXTHOR) + "\n")
    return lexicon, synthesize(LINE, folder / "lexicon.wav", lexicon=lexicon), synthesize(LINE, folder / "plain.wav")


def test_espeak_speaks_an_invented_word_as_the_lexicon_says(spoken):
    lexicon, track, plain = spoken
    expected = [("Z", -1), ("IH", 1), ("K", -1), ("S", -1), ("TH", -1), ("AO", 0), ("R", -1)]
    assert _word(track, "zyxthor") == expected and not track.warnings
    assert [p for p, _ in _word(plain, "zyxthor")] != [p for p, _ in expected]  # espeak-ng's own guess differs
    assert all(s.end > s.start for s in track.segments)
    assert [s.word for s in track.segments if not s.is_silence][:4] == ["hello"] * 4  # the other words keep theirs
    assert _word(track, "come") == _word(plain, "come")


def test_the_aligner_takes_the_lexicon_pronunciation(spoken):
    lexicon, track, _ = spoken
    aligned = phonemes_for_audio(track.audio, LINE, lexicon=lexicon)
    assert [p for p, _ in _word(aligned, "zyxthor")] == ["Z", "IH", "K", "S", "TH", "AO", "R"]
    assert _word(aligned, "zyxthor")[1] == ("IH", 1)
    guessed = phonemes_for_audio(track.audio, LINE)  # without it, the G2P's guess
    assert [p for p, _ in _word(guessed, "zyxthor")] != ["Z", "IH", "K", "S", "TH", "AO", "R"]


def test_inventory_phonemes_the_aligner_and_espeak_spell_otherwise(tmp_path):
    lexicon = parse_lexicon("YUMA  YU1 M AX0\n")
    track = synthesize("From Yuma.", tmp_path / "yuma.wav", lexicon=lexicon)
    assert _word(track, "yuma") == [("YU", 1), ("M", -1), ("AX", 0)] and not track.warnings
    aligned = phonemes_for_audio(track.audio, "From Yuma.", lexicon=lexicon)
    assert [p for p, _ in _word(aligned, "yuma")] == ["Y", "UW", "M", "AH"]  # the acoustic model's phones


def test_a_french_ipa_entry_is_spoken_and_aligned(tmp_path):
    lexicon = parse_lexicon("zyxthor  z i k s t ɔ ʁ\n", language="fr")
    line = "Bonjour Zyxthor et Pierre."
    track = synthesize(line, tmp_path / "fr.wav", voice="fr", lexicon=lexicon)
    assert [p for p, _ in _word(track, "zyxthor")] == ["z", "i", "k", "s", "t", "ɔ", "ʁ"] and not track.warnings
    aligned = phonemes_for_audio(track.audio, line, language="fr", lexicon=lexicon)
    assert [p for p, _ in _word(aligned, "zyxthor")] == ["z", "i", "k", "s", "t", "ɔ", "ʁ"]
    assert [p for p, _ in _word(aligned, "pierre")] == [p for p, _ in _word(track, "pierre")]


def test_phones_espeak_cannot_be_given_are_refused(tmp_path):
    with pytest.raises(PhonemeError, match="fr voice cannot be given the phone θ"):
        synthesize("Bonjour Thor.", tmp_path / "a.wav", voice="fr", lexicon=parse_lexicon("thor  θ ɔ ʁ\n", language="fr"))
    with pytest.raises(PhonemeError, match="no verified table for nl"):
        synthesize("Hallo Thor.", tmp_path / "b.wav", voice="nl", lexicon=parse_lexicon("thor  t ɔ r\n", language="nl"))
    with pytest.raises(OptionError, match="the lexicon is in en-us"):
        synthesize("Bonjour Zyxthor.", tmp_path / "c.wav", voice="fr", lexicon=parse_lexicon("ZYXTHOR  Z IH1 K\n"))
    with pytest.raises(OptionError, match="flite cannot be given a pronunciation.*'zyxthor'.*espeak-ng"):
        synthesize(LINE, tmp_path / "d.wav", engine="flite", lexicon=parse_lexicon("ZYXTHOR  Z IH1 K\n"))
    with pytest.raises(OptionError, match="English aligner takes an English"):
        pronunciation_lists(["gérard"], Lexicon("fr", {"gérard": (("ʒ",),)}))


# -- the CLI verbs -------------------------------------------------------------------------------
def test_lexicon_add_and_show(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    added = runner.invoke(lexicon_app, ["add", "Zyxthor", "Z", "IH1", "K", "S", "TH", "AO0", "R"])
    assert added.exit_code == 0, added.output
    assert added.stdout == "ZYXTHOR  Z IH1 K S TH AO0 R\n"
    assert read_lexicon(tmp_path / "lexicon.dict").lookup("zyxthor") == (ZYXTHOR,)  # the project lexicon
    french = runner.invoke(lexicon_app, ["add", "Gérard", "ʒ e ʁ a ʁ", "--language", "fr", "--lexicon", "names/fr.dict"])
    assert french.exit_code == 0 and french.stdout == "gérard  ʒ e ʁ a ʁ\n"
    shown = runner.invoke(lexicon_app, ["show"])
    assert shown.exit_code == 0 and shown.stdout == "ZYXTHOR  Z IH1 K S TH AO0 R\n"
    assert runner.invoke(lexicon_app, ["show", "--lexicon", "names/fr.dict", "--language", "fr"]).stdout == "gérard  ʒ e ʁ a ʁ\n"


def test_lexicon_cli_errors_exit_with_their_codes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    bad = runner.invoke(lexicon_app, ["add", "Zyxthor", "Z", "Q"])
    assert isinstance(bad.exception, PhonemeError) and bad.exception.exit_code == 65 and "'Q'" in str(bad.exception)
    missing = runner.invoke(lexicon_app, ["show", "--lexicon", "absent.dict"])
    assert isinstance(missing.exception, InputFileError) and missing.exception.exit_code == 66
    language = runner.invoke(lexicon_app, ["add", "Thor", "t", "--language", "xx-nowhere"])
    assert isinstance(language.exception, OptionError) and language.exception.exit_code == 64
    assert runner.invoke(lexicon_app, ["add", "Zyxthor"]).exit_code == 2  # no phonemes: a usage error
    assert not (tmp_path / "lexicon.dict").exists()
    assert run(["lexicon", "add", "Zyxthor", "Z", "Q"]) == 65  # through usdface's own error boundary
    assert run(["lexicon", "show", "--lexicon", "absent.dict"]) == 66
    assert run(["lexicon", "add", "Zyxthor", "Z", "IH1", "K", "S", "TH", "AO0", "R"]) == 0
    assert read_lexicon(tmp_path / "lexicon.dict").lookup("zyxthor") == (ZYXTHOR,)


def test_phonemes_command_takes_a_lexicon(tmp_path, capsys):
    lexicon = tmp_path / "names.dict"
    add_entry(lexicon, "Zyxthor", "Z IH1 K S TH AO0 R")
    assert run(["phonemes", "--text", "Zyxthor waits.", "--lexicon", str(lexicon), "--format", "tsv"]) == 0
    rows = [line.split("\t") for line in capsys.readouterr().out.splitlines()[1:]]
    assert [row[0] for row in rows if row[3] == "zyxthor"] == ["Z", "IH", "K", "S", "TH", "AO", "R"]


# -- the mnemonic tables speak their phones ------------------------------------------------------
def _names(count: int) -> list[str]:
    """``count`` invented words, one per phone under test (zyxa, zyxb, ... zyxba, ...)."""
    letters = "abcdefghijklmnopqrstuvwxyz"
    return [f"zyx{letters[k // 26]}{letters[k % 26]}" for k in range(count)]


def _each_said(tmp_path, voice: str, lexicon: Lexicon) -> dict[str, list[str]]:
    """What espeak-ng said for every word of ``lexicon``, spoken in one line (no warnings)."""
    words = list(lexicon.entries)
    track = synthesize(", ".join(words) + ".", tmp_path / f"{voice}.wav", voice=voice, lexicon=lexicon)
    assert not track.warnings, track.warnings
    return {word: [s.phoneme for s in track.segments if s.word == word.casefold()] for word in words}


def test_every_english_mnemonic_speaks_its_phoneme(tmp_path):
    table = data()["english"]["espeak"]
    entries = {}
    for name, phone in zip(_names(len(table)), table):
        entries[name.upper()] = (("HH", f"{phone}1", "D") if is_vowel(phone) else ("AA1", phone, "AA0"),)
    said = _each_said(tmp_path, "en-us", Lexicon("en-us", entries))
    assert {word: said[word] for word in entries} == {word: [p.rstrip("01") for p in given[0]] for word, given in entries.items()}


@pytest.mark.parametrize("language", sorted(data()["espeak"]))
def test_every_ipa_mnemonic_speaks_its_phone(tmp_path, language):
    table = data()["espeak"][language]
    vowel = next(v for v in ("a", "ə", "ɑ", "e", "i") if v in table)
    entries = {}
    for name, phone in zip(_names(len(table)), table):
        entries[name] = (("p", phone) if ipa.features(phone).kind == ipa.VOWEL else (vowel, phone, vowel),)
    said = _each_said(tmp_path, language, Lexicon(language, entries))
    assert said == {word: list(given[0]) for word, given in entries.items()}


def test_a_file_heading_says_which_phones_it_holds(tmp_path):
    english, french = tmp_path / "en.dict", tmp_path / "fr.dict"
    add_entry(english, "Zyxthor", "Z IH1 K S TH AO0 R")
    add_entry(french, "Gérard", "ʒ e ʁ a ʁ", language="fr")
    assert english.read_text(encoding="utf-8").splitlines()[0] == ";;; usdface pronunciation lexicon (ARPAbet, en-us)"
    assert french.read_text(encoding="utf-8").splitlines()[0] == ";;; usdface pronunciation lexicon (IPA, fr)"
    with pytest.raises(InputFileError, match="en.dict:1: this lexicon holds ARPAbet phones; read it in English"):
        read_lexicon(english, language="fr")
    with pytest.raises(InputFileError, match="fr.dict:1: this lexicon holds IPA phones; read it in its language, fr"):
        add_entry(french, "Zyxthor", "Z IH1 K")
