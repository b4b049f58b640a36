"""The language registry (``usdface.languages``), ``usdface languages``, and text normalisation in other scripts."""

from __future__ import annotations

import json
import unicodedata

import pytest

from usdface import languages as registry
from usdface.cli import run
from usdface.errors import OptionError
from usdface.speech import espeak, text
from usdface.visemes import viseme_set

pytestmark = pytest.mark.skipif(not registry.installed_voices(), reason="espeak-ng's voice files are not installed")


@pytest.mark.parametrize(
    ("given", "code"),
    [("fr", "fr-fr"), ("FR_fr", "fr-fr"), ("roa/fr", "fr-fr"), ("French (Belgium)", "fr-be"), ("fr+m3", "fr-fr"),
     ("en", "en-us"), ("en-GB", "en-gb"), ("zh", "cmn"), ("Russian", "ru"), ("pt-BR", "pt-br")],
)
def test_a_language_by_its_code_alias_voice_or_name(given: str, code: str) -> None:
    assert registry.language(given).code == code


def test_an_unknown_language_names_the_close_ones() -> None:
    with pytest.raises(OptionError, match=r"no language 'frx'.*fr-fr.*usdface languages"):
        registry.language("frx")


def test_every_installed_language_voice_is_listed_once_with_a_sample_in_its_script() -> None:
    listed = registry.languages()
    codes = [entry.code for entry in listed]
    assert len(codes) == len(set(codes)) >= 100
    assert {"fr-fr", "de", "es", "it", "pt", "ru", "cs", "pl", "fi", "tr", "hi", "ja", "cmn", "ar"} <= set(codes)
    table = registry._table()["language"]
    for entry in listed:
        assert entry.code in table, f"{entry.code} has no row in {registry.DATA_FILE.name}"
        assert entry.script != "Zzzz" and entry.sample, entry.code
        letters = [c for c in entry.sample if c.isalpha()]
        scripts = {unicodedata.name(c).split()[0] for c in letters} - {"MODIFIER"}  # Hawaiian's okina
        if entry.script == "Latn":
            assert scripts == {"LATIN"}, (entry.code, scripts)
        elif entry.script in {"Cyrl", "Deva", "Arab", "Hebr", "Grek", "Geor", "Armn", "Thai"}:
            assert "LATIN" not in scripts, (entry.code, entry.sample)
    assert sum(entry.left_out is not None for entry in listed) <= 5
    assert all(entry.rtl == (entry.script in registry.RTL_SCRIPTS) for entry in listed)


def test_every_sample_holds_a_bilabial_its_voice_speaks() -> None:
    """The samples are the speak test's: each language's own espeak-ng gives it a bilabial phone."""
    closed = viseme_set("madsen4")
    missing = []
    for entry in registry.languages():
        if entry.english or entry.left_out:
            continue
        phones = [p for word in espeak.ipa_words(text.normalise(entry.sample, language=entry.code), entry.voice) for p, _ in word]
        if not any(closed.viseme_of(p) == closed.closed for p in phones):
            missing.append(entry.code)
    assert not missing


def test_usdface_languages_lists_every_language_and_what_works(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["languages", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [row["code"] for row in rows] == [entry.code for entry in registry.languages()]
    french = next(row for row in rows if row["code"] == "fr-fr")
    assert french["speak"] == "yes" and french["voice"] == "roa/fr" and not french["english"]
    assert french["sync with transcript"] and french["sync without"]
    english = next(row for row in rows if row["code"] == "en-us")
    assert english["english"] and english["sync with transcript"] != french["sync with transcript"]
    assert next(row for row in rows if row["code"] == "ar")["rtl"]
    assert run(["languages"]) == 0
    table = capsys.readouterr().out
    assert table.splitlines()[0].split()[:3] == ["code", "name", "script"]
    assert f"{len(rows)} languages" in table


@pytest.mark.parametrize(
    ("language", "written", "spoken"),
    [
        ("fr", "J'ai 21 ans.", ["j'ai", "vingt", "et", "un", "ans"]),
        ("de", "Ich habe 3 Hunde.", ["ich", "habe", "drei", "hunde"]),
        ("ru", "Мне 21 год.", ["мне", "двадцать", "один", "год"]),
        ("ar", "عمري ٢١ سنة.", ["عمري", "واحد", "و", "عشرون", "سنة"]),
        ("he", "אני בן 21.", ["אני", "בן", "עשרים", "ואחת"]),
        ("hi", "मेरी उम्र 21 साल है।", ["मेरी", "उम्र", "21", "साल", "है"]),  # espeak-ng reads the digits
        ("mt", "Id-dar hija kbira.", ["id-dar", "hija", "kbira"]),
    ],
)
def test_words_in_other_scripts_with_numbers_in_the_language(language: str, written: str, spoken: list[str]) -> None:
    assert text.words(written, language=language) == spoken


def test_unspaced_scripts_split_into_characters_and_keep_their_numbers() -> None:
    assert text.words("我今年21岁。", language="cmn") == ["我", "今", "年", "21", "岁"]
    assert "21" in text.words("私は21歳です。", language="ja")


def test_english_normalisation_is_unchanged_by_the_language_option() -> None:
    line = "Dr. Smith paid $3.50 on the 2nd of May, 1999!"
    assert text.normalise(line) == text.normalise(line, language="en-us") == text.normalise(line, language="en-gb")
