"""``--language L`` end to end: options, the voice that speaks, batch manifests, imports, exports, captions, the studio."""

from __future__ import annotations

import csv
import json
import unicodedata
from pathlib import Path

import numpy as np
import pytest
import soundfile

from usdface import interchange
from usdface.batch import _shot_options, read_manifest
from usdface.cli import run
from usdface.errors import OptionError, PhonemeError
from usdface.interchange.model import ShotTrack
from usdface.languages import language
from usdface.pipeline import ShotOptions, build_shot, speech_language, with_language
from usdface.track import DEFAULT_LANGUAGE
from usdface.usd.shot import ShotPaths, open_shot, prepare_folder
from usdface.usd.track_prims import read_track

from .test_track_language import LINES, ipa_track


def test_shot_options_keep_the_language_as_its_code():
    assert ShotOptions().language is None
    assert ShotOptions(language="FR").language == language("fr").code
    with pytest.raises(OptionError):
        ShotOptions(language="zz-nowhere")


def test_the_voice_that_speaks_each_language():
    assert speech_language(None) == (DEFAULT_LANGUAGE, None)  # English as before: the engine's default voice
    assert speech_language(None, "flite", "slt") == (DEFAULT_LANGUAGE, "slt")
    french = language("fr")
    assert speech_language("fr") == (french.code, french.voice)  # the language's own espeak-ng voice
    assert speech_language(None, "espeak-ng", "fr+f3") == (french.code, "fr+f3")  # --voice alone names the language
    assert speech_language("fr", "espeak-ng", "+f3") == (french.code, f"{french.voice}+f3")  # a variant of its voice
    assert speech_language("de", "espeak-ng", "fr") == (language("de").code, "fr")  # the voice says who speaks
    assert speech_language(None, "espeak-ng", "zz-nonexistent") == (DEFAULT_LANGUAGE, "zz-nonexistent")
    with pytest.raises(OptionError, match="flite speaks English only"):
        speech_language("fr", "flite")
    assert speech_language("en-gb", "flite")[0] == language("en-gb").code


def test_a_front_ends_own_language_is_kept():
    track = ipa_track("fr")
    assert with_language(track, "fr") is track
    assert with_language(track, "de").language == "fr"
    english = with_language(track, DEFAULT_LANGUAGE)
    assert english.language == "fr"
    from dataclasses import replace

    assert with_language(replace(track, language=DEFAULT_LANGUAGE), "fr").language == "fr"


@pytest.mark.parametrize(
    "argv",
    [
        ("speak", "Bonjour", "-o", "{out}", "--language", "frx"),
        ("sync", "{wav}", "-o", "{out}", "--language", "frx"),
        ("phonemes", "--text", "Bonjour", "--language", "frx"),
        ("phonemes", "{wav}", "--language", "frx"),
        ("batch", "{manifest}", "-o", "{out}", "--language", "frx"),
        ("import", "{textgrid}", "-o", "{out}", "--language", "frx"),
    ],
    ids=["speak", "sync", "phonemes-text", "phonemes-audio", "batch", "import"],
)
def test_an_unknown_language_is_an_option_error(tmp_path, capsys, argv):
    wav = tmp_path / "take.wav"
    soundfile.write(wav, np.zeros(1600, dtype=np.int16), 16000)
    manifest = tmp_path / "lines.csv"
    manifest.write_text("name,text\na,Bonjour\n", encoding="utf-8")
    textgrid = _textgrid(tmp_path / "line.TextGrid", [("b", 0.1, 0.2)], [("bon", 0.1, 0.2)])
    paths = {"out": tmp_path / "out", "wav": wav, "manifest": manifest, "textgrid": textgrid}
    status = run([part.format(**paths) for part in argv])
    message = capsys.readouterr().err
    assert status == OptionError.exit_code, message
    assert "frx" in message and "fr" in message.replace("frx", "")  # names the close match
    assert not (tmp_path / "out" / "shot.usda").exists()


# -- batch -----------------------------------------------------------------

def test_the_manifest_language_column_and_the_batch_default(tmp_path):
    manifest = tmp_path / "lines.csv"
    with manifest.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["name", "text", "language", "voice"])
        writer.writerows([["fr", "Bonjour maman", "fr", ""], ["ru", "Мама мыла раму", "RU", ""], ["plain", "Hello Bob", "", ""],
                          ["voiced", "Guten Tag", "", "de"]])
    rows = {row.name: row for row in read_manifest(manifest, tmp_path / "out")}
    assert dict(rows["fr"].options)["language"] == "fr"
    assert "language" not in dict(rows["plain"].options)
    assert _shot_options(rows["ru"], None).language == language("ru").code
    assert _shot_options(rows["plain"], None).language is None
    defaulted = {row.name: row for row in read_manifest(manifest, tmp_path / "out", language="de")}
    assert dict(defaulted["plain"].options)["language"] == "de"
    assert dict(defaulted["fr"].options)["language"] == "fr"  # a row's own cell wins
    assert defaulted["plain"].key() != rows["plain"].key()  # a new language remakes the shot
    bad = tmp_path / "bad.csv"
    bad.write_text("name,text,language\na,hi,zz-nowhere\n", encoding="utf-8")
    with pytest.raises(OptionError):
        _shot_options(read_manifest(bad, tmp_path / "out")[0], None)


# -- shots of other languages, their exports and captions --------------------

def _shot(tmp_path: Path, code: str, reduction: int = 3) -> Path:
    track = ipa_track(code)
    paths = prepare_folder(tmp_path / f"shot_{code}")
    wav = paths.folder / "dialogue.wav"
    soundfile.write(wav, np.zeros(int(track.duration * 16000) + 1, dtype=np.int16), 16000)
    return build_shot(track, paths, ShotOptions(language=code, reduction=reduction, level_articulation=False), wav)


@pytest.mark.parametrize("code", sorted(LINES))
def test_a_shot_records_its_language_and_keeps_its_ipa_phones(tmp_path, code):
    shot = _shot(tmp_path, code, reduction=1)
    composed = read_track(open_shot(shot))
    assert composed.info.language == code
    phones = [p for c in composed.markers for p in c.marker.phonemes if p != "SIL"]
    assert phones == [unicodedata.normalize("NFC", p) for _, word in LINES[code][1] for p in word]
    assert {c.marker.word for c in composed.markers} - {""} == {w for w, _ in LINES[code][1]}
    assert ShotTrack.from_shot(shot).language == code


@pytest.mark.parametrize("code", sorted(LINES))
def test_every_export_of_a_shot_in_another_language(tmp_path, code):
    shot = _shot(tmp_path, code)
    for adapter in interchange.adapters():
        if not adapter.can_export or adapter.name == "livelink":
            continue
        out = tmp_path / f"line{adapter.suffixes[0]}"
        interchange.export(shot, out, adapter.name)
        assert out.stat().st_size > 0, adapter.name
    words = [w for w, _ in LINES[code][1]]
    textgrid = (tmp_path / "line.textgrid").read_text(encoding="utf-8")
    assert all(f'"{word}"' in textgrid for word in words)
    assert '"ʁ"' in textgrid or '"ħ"' in textgrid or '"ɨ"' in textgrid  # IPA phones as IPA
    vtt = (tmp_path / "line.vtt").read_text(encoding="utf-8")
    assert f"<lang {code}>" in vtt and words[0] in vtt
    srt = (tmp_path / "line.srt").read_text(encoding="utf-8")
    assert "<lang" not in srt and words[0] in srt
    assert words[0] in (tmp_path / "line.pgo").read_text(encoding="utf-8")


def test_an_english_shot_has_no_language_span_in_its_captions(tmp_path):
    from usdface.interchange.captions import Caption, to_webvtt

    assert "<lang" not in to_webvtt([Caption(0.0, 1.0, "Bob met Pam")])


def test_captions_of_a_script_without_spaces_join_its_words():
    from usdface.interchange.captions import caption_cues
    from usdface.interchange.model import Word

    words = [Word("你好", 0.0, 0.4, 0), Word("世界", 0.4, 0.8, 1), Word("Bob", 0.8, 1.0, 2)]
    assert [c.text for c in caption_cues(words)] == ["你好世界 Bob"]


# -- imports -----------------------------------------------------------------

def _textgrid(path: Path, phones: list[tuple[str, float, float]], words: list[tuple[str, float, float]]) -> Path:
    from praatio import textgrid as praat

    end = max(e for _, _, e in phones) + 0.1
    grid = praat.Textgrid()
    grid.addTier(praat.IntervalTier("words", [(s, e, w) for w, s, e in words], 0.0, end))
    grid.addTier(praat.IntervalTier("phones", [(s, e, p) for p, s, e in phones], 0.0, end))
    grid.save(str(path), format="long_textgrid", includeBlankSpaces=True)
    return path


FRENCH_PHONES = [("b", 0.10, 0.18), ("ɔ̃", 0.18, 0.30), ("ʒ", 0.30, 0.38), ("u", 0.38, 0.46), ("ʁ", 0.46, 0.55),
                 ("m", 0.60, 0.68), ("a", 0.68, 0.78), ("m", 0.78, 0.85), ("ɑ̃", 0.85, 1.0)]
FRENCH_WORDS = [("Bonjour", 0.10, 0.55), ("maman", 0.60, 1.0)]


def test_an_ipa_textgrid_imports_with_its_language(tmp_path):
    grid = _textgrid(tmp_path / "fr.TextGrid", FRENCH_PHONES, FRENCH_WORDS)
    status = run(["import", str(grid), "-o", str(tmp_path / "shot"), "--language", "fr", "--reduction", "1"])
    assert status == 0
    composed = read_track(open_shot(tmp_path / "shot"))
    assert composed.info.language == language("fr").code
    phones = [p for c in composed.markers for p in c.marker.phonemes if p != "SIL"]
    assert phones == [unicodedata.normalize("NFC", p) for p, _, _ in FRENCH_PHONES]
    closed = [c.marker for c in composed.markers if c.marker.phonemes in (("b",), ("m",))]
    assert closed and all(m.viseme == closed[0].viseme for m in closed)  # the bilabials share the closed viseme
    exported = tmp_path / "again.TextGrid"
    interchange.export(tmp_path / "shot", exported)
    again = interchange.import_track(exported, language="fr").phonemes
    assert [s.phoneme for s in again.speech()] == phones


def test_an_ipa_textgrid_without_its_language_says_to_give_it(tmp_path):
    grid = _textgrid(tmp_path / "fr.TextGrid", FRENCH_PHONES, FRENCH_WORDS)
    with pytest.raises(PhonemeError, match="--language"):
        interchange.import_track(grid)


def test_a_viseme_file_imports_with_the_language_given(tmp_path):
    cues = tmp_path / "cues.json"
    cues.write_text(json.dumps({"metadata": {"duration": 1.0}, "mouthCues": [{"start": 0.0, "end": 0.4, "value": "X"},
                                                                            {"start": 0.4, "end": 1.0, "value": "A"}]}))
    shot = interchange.import_shot(cues, tmp_path / "shot", "rhubarb-json", options=ShotOptions(language="ar"))
    assert read_track(open_shot(shot)).info.language == language("ar").code
    plain = interchange.import_shot(cues, tmp_path / "plain", "rhubarb-json")
    assert read_track(open_shot(plain)).info.language == DEFAULT_LANGUAGE


# -- the studio ----------------------------------------------------------------

@pytest.mark.parametrize("code", ["ar", "ru"])
def test_the_studio_page_gets_the_language_and_its_direction(tmp_path, code):
    from usdface.studio.session import ShotSession

    state = ShotSession(_shot(tmp_path, code)).state()
    expected = language(code)
    assert state["language"]["code"] == expected.code
    assert state["language"]["rtl"] is expected.rtl
    assert state["language"]["rtl"] is (code == "ar")
    assert state["language"]["phonesLang"] == f"{expected.code}-fonipa"
    assert {w["word"] for w in state["words"]} == {w for w, _ in LINES[code][1]}


def test_an_english_shot_in_the_studio_is_english_left_to_right(tmp_path):
    from usdface.studio.session import language_of

    assert language_of(DEFAULT_LANGUAGE)["rtl"] is False
    assert language_of(DEFAULT_LANGUAGE)["phonesLang"] == DEFAULT_LANGUAGE  # ARPAbet, not IPA
    assert language_of("zz-hand-edited") == {"code": "zz-hand-edited", "name": "zz-hand-edited", "rtl": False, "script": "",
                                             "phonesLang": "zz-hand-edited"}


def test_the_page_sets_lang_and_dir_on_the_word_row():
    static = Path(__import__("usdface.studio", fromlist=["x"]).__file__).parent / "static"
    script = (static / "studio.js").read_text(encoding="utf-8")
    assert 'words.dir = lang.rtl ? "rtl" : "ltr"' in script and "words.lang = lang.code" in script
    css = (static / "studio.css").read_text(encoding="utf-8")
    for family in ("Noto Sans Devanagari", "Noto Sans Arabic", "Noto Sans CJK SC", "Charis SIL"):
        assert family in css
    assert "@import" not in css and "url(" not in css  # nothing fetched


def test_paths_of_the_shot_folder_are_unchanged_by_the_language(tmp_path):
    shot = _shot(tmp_path, "fr")
    assert ShotPaths.of(shot).track.is_file()


# -- speaking another language (espeak-ng) ------------------------------------------

def test_speak_in_french_records_the_language_and_closes_the_lips(tmp_path, capsys):
    out = tmp_path / "fr"
    assert run(["speak", "Bonjour maman, je m'appelle Pierre.", "--language", "fr", "-o", str(out), "--reduction", "1"]) == 0
    composed = read_track(open_shot(out))
    assert composed.info.language == language("fr").code
    assert "espeak-ng" in composed.info.engine
    phones = {p for c in composed.markers for p in c.marker.phonemes}
    assert {"b", "m", "ʁ"} <= phones and not phones & {"B", "M", "R"}  # IPA, not ARPAbet
    closed = {c.marker.viseme for c in composed.markers if set(c.marker.phonemes) & {"b", "m", "p"}}
    assert closed == {"MBP"}
    # --voice alone names the language; the same phones come back
    assert run(["speak", "Bonjour maman", "--voice", "fr", "-o", str(tmp_path / "voiced")]) == 0
    assert read_track(open_shot(tmp_path / "voiced")).info.language == language("fr").code


def test_phonemes_in_russian_are_ipa_with_their_language(capsys):
    assert run(["phonemes", "--text", "Мама мыла раму.", "--language", "ru"]) == 0
    printed = capsys.readouterr().out
    assert "мыла" in printed  # written as it is, not escaped
    document = json.loads(printed)
    assert document["language"] == language("ru").code
    phones = [p["phoneme"] for p in document["phonemes"] if p["phoneme"] != "SIL"]
    assert phones[0] == "m" and all(not p.isupper() for p in phones)
    assert {p["word"].casefold() for p in document["phonemes"]} - {""} == {"мама", "мыла", "раму"}


def test_flite_with_another_language_is_refused(tmp_path, capsys):
    assert run(["speak", "Bonjour", "--language", "fr", "--engine", "flite", "-o", str(tmp_path / "x")]) == OptionError.exit_code
    assert "flite speaks English only" in capsys.readouterr().err
