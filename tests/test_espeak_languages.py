"""espeak-ng in every language: IPA phones with exact timing, each in the inventory, each with a viseme."""

from __future__ import annotations

import unicodedata
from functools import cache

import pytest

from usdface import ipa
from usdface.errors import PhonemeError
from usdface.speech import espeak
from usdface.track import SILENCE
from usdface.visemes import viseme_set

# Letters of the scripts espeak-ng reads, named as the Unicode character database names them.
_SCRIPTS = (
    "LATIN SMALL LETTER", "CYRILLIC SMALL LETTER", "GREEK SMALL LETTER", "ARABIC LETTER", "HEBREW LETTER",
    "DEVANAGARI LETTER", "BENGALI LETTER", "GURMUKHI LETTER", "GUJARATI LETTER", "ORIYA LETTER", "TAMIL LETTER",
    "TELUGU LETTER", "KANNADA LETTER", "MALAYALAM LETTER", "SINHALA LETTER", "THAI CHARACTER", "GEORGIAN LETTER",
    "ARMENIAN SMALL LETTER", "ETHIOPIC SYLLABLE", "HIRAGANA LETTER", "KATAKANA LETTER", "MYANMAR LETTER",
    "CHEROKEE LETTER",
)


@cache
def _letter_text() -> str:
    """Three-letter nonsense words in every script, so every voice reads many of its letters."""
    letters: dict[str, list[str]] = {name: [] for name in _SCRIPTS}
    for code in range(0x20, 0x13A0 + 0x60):
        name = unicodedata.name(chr(code), "")
        script = next((s for s in _SCRIPTS if name.startswith(s)), None)
        if script and len(letters[script]) < 90:
            letters[script].append(chr(code))
    return " . ".join(" ".join("".join(chars[i:i + 3]) for i in range(0, len(chars), 3)) for chars in letters.values())


def test_every_phone_every_voice_writes_is_in_the_inventory() -> None:
    """Every espeak-ng language reads letters of every script; each phone it writes parses (or the error names it)."""
    voices = espeak.EspeakEngine().voices()
    assert len(voices) > 100
    text = _letter_text() + " . mama papa baba 1234567"
    unmapped: dict[str, str] = {}
    for voice in voices:
        if espeak.speaks_english(voice):
            continue
        try:
            words = espeak.ipa_words(text, voice)
        except PhonemeError as error:
            unmapped[voice] = str(error)
            continue
        assert words, voice
    assert not unmapped, unmapped


def test_french_speaks_in_ipa_with_words_and_closed_lips() -> None:
    speech = espeak.EspeakEngine().speak("Bonjour, je m'appelle Pierre.", "fr", rate=None, pitch=None, volume=None)
    spoken = [s for s in speech.segments if s.phoneme != SILENCE]
    assert [s.phoneme for s in spoken[:5]] == ["b", "ɔ̃", "ʒ", "u", "ʁ"]
    assert {s.word for s in spoken} == {"bonjour", "je", "m'appelle", "pierre"}
    assert all(ipa.is_ipa_phone(s.phoneme) for s in spoken)
    closed = [s for s in spoken if viseme_set("madsen4").viseme_of(s.phoneme) == "closed"]
    assert [s.phoneme for s in closed] == ["b", "m", "p", "p"]
    assert abs(speech.segments[-1].end - len(speech.pcm) / speech.sample_rate) < 1e-9
    assert any(s.stress == 1 for s in spoken)


def test_a_lone_modifier_joins_the_phone_before_it() -> None:
    speech = espeak.EspeakEngine().speak("Привет мир.", "ru", rate=None, pitch=None, volume=None)
    phones = [s.phoneme for s in speech.segments if s.phoneme != SILENCE]
    assert "rʲ" in phones and "mʲ" in phones and "ʲ" not in phones


def test_english_voices_keep_the_arpabet_phonemes() -> None:
    speech = espeak.EspeakEngine().speak("Hello big world.", "en-gb", rate=None, pitch=None, volume=None)
    assert [s.phoneme for s in speech.segments if s.phoneme != SILENCE][:4] == ["HH", "AH", "L", "OW"]


def test_an_unknown_phone_at_run_time_is_an_error_that_names_it() -> None:
    with pytest.raises(PhonemeError, match="'Ж'"):
        espeak._ipa_parts("Жa")


def test_every_language_speaks_its_sample_with_a_closed_viseme() -> None:
    """One sentence per espeak-ng language, in its own script: it is spoken in that language, and its bilabial closes the lips."""
    from usdface.languages import languages

    engine = espeak.EspeakEngine()
    closed = viseme_set("madsen4")
    failures: dict[str, str] = {}
    spoken = 0
    for language in languages():
        if language.left_out:
            continue
        speech = engine.speak(language.sample, language.voice, rate=None, pitch=None, volume=None)
        phones = [s.phoneme for s in speech.segments if s.phoneme != SILENCE]
        spoken += 1
        if not any(closed.viseme_of(p) == closed.closed for p in phones):
            failures[language.code] = " ".join(phones)
        if speech.warnings:  # said in another language, not in its own
            failures[language.code] = " ".join(speech.warnings)
    assert spoken >= len(languages()) - 5
    assert not failures, failures


def test_words_espeak_ng_says_in_another_language_are_named_in_a_warning(tmp_path) -> None:
    """Kanji the Japanese voice cannot read, and an English name in Russian, are spoken in English: the track says so."""
    japanese = espeak.EspeakEngine().synthesize("私の名前はマリです", tmp_path / "ja.wav", voice="jpx/ja")
    assert any("'私'" in w and "as en" in w and "kana" in w for w in japanese.track.warnings), japanese.track.warnings
    russian = espeak.EspeakEngine().synthesize("Привет John", tmp_path / "ru.wav", voice="ru")
    assert any("'john'" in w and "as en, not ru" in w for w in russian.track.warnings), russian.track.warnings
    assert not espeak.EspeakEngine().synthesize("Мама мыла раму", tmp_path / "ok.wav", voice="ru").track.warnings
