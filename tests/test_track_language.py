"""A track's language: on PhonemeTrack, in its JSON, on the shot's track prim, read back (old shots read as English)."""

from __future__ import annotations

import unicodedata

import pytest
from pxr import Sdf, Usd

from usdface.track import DEFAULT_LANGUAGE, PhonemeSegment, PhonemeTrack, fill_silence
from usdface.usd import usda_text
from usdface.usd.shot import TRACK_PRIM
from usdface.usd.track_prims import TrackInfo, read_track, write_track_layer
from usdface.visemes.markers import VisemeMarker

NFC = lambda text: unicodedata.normalize("NFC", text)  # noqa: E731

# (language, transcript, [(word, IPA phones)]): each line as espeak-ng phonemises it.
LINES = {
    "fr": ("Bonjour maman", [("Bonjour", ["b", "ɔ̃", "ʒ", "u", "ʁ"]), ("maman", ["m", "a", "m", "ɑ̃"])]),
    "ru": ("Мама мыла раму", [("Мама", ["m", "a", "m", "ə"]), ("мыла", ["m", "ɨ", "l", "ə"]), ("раму", ["r", "a", "m", "ʊ"])]),
    "ar": ("مرحبا بكم", [("مرحبا", ["m", "a", "r", "ħ", "a", "b", "aː"]), ("بكم", ["b", "i", "k", "u", "m"])]),
}


def ipa_track(code: str) -> PhonemeTrack:
    transcript, words = LINES[code]
    segments, time = [], 0.05
    for index, (word, phones) in enumerate(words):
        for phone in phones:
            segments.append(PhonemeSegment(NFC(phone), time, time + 0.08, word, index))
            time += 0.08
        time += 0.05
    return PhonemeTrack(fill_silence(segments, time + 0.05), time + 0.05, "tts", "espeak-ng test", transcript, language=code)


def ipa_markers(track: PhonemeTrack) -> list[VisemeMarker]:
    """One marker per phone (the viseme names do not matter to the layer)."""
    positions: dict[int, int] = {}
    markers = []
    for number, segment in enumerate(track.segments):
        if segment.is_silence:
            name = f"sil_{number:03d}"
        else:
            positions[segment.word_index] = positions.get(segment.word_index, -1) + 1
            name = f"w{segment.word_index:03d}_p{positions[segment.word_index]:02d}"
        markers.append(VisemeMarker(name, "sil" if segment.is_silence else "AA", segment.start, segment.duration,
                                    (segment.phoneme,), segment.word, segment.word_index))
    return markers


def composed(path):
    """The track of ``path`` as a shot composes it (the shot layer defines /Shot; the track layer only goes over it)."""
    root = Sdf.Layer.CreateAnonymous(".usda")
    root.subLayerPaths = [str(path)]
    Sdf.PrimSpec(root, "Shot", Sdf.SpecifierDef, "Xform")
    return read_track(Usd.Stage.Open(root))


def test_a_track_is_english_unless_it_says_otherwise():
    assert PhonemeTrack((), 1.0, "tts").language == DEFAULT_LANGUAGE == "en-us"
    assert TrackInfo("fd16", 1, "tts").language == DEFAULT_LANGUAGE


@pytest.mark.parametrize("code", sorted(LINES))
def test_json_keeps_the_language_and_ipa_phones(code):
    track = ipa_track(code)
    again = PhonemeTrack.from_json(track.to_json())
    assert again == track
    assert again.language == code
    assert [s.phoneme for s in again.speech()] == [NFC(p) for _, phones in LINES[code][1] for p in phones]


def test_json_without_a_language_is_english():
    document = '{"source": "tts", "duration": 1.0, "phonemes": [{"phoneme": "SIL", "start": 0.0, "end": 1.0}]}'
    assert PhonemeTrack.from_json(document).language == DEFAULT_LANGUAGE


@pytest.mark.parametrize("code", sorted(LINES))
def test_the_track_prim_keeps_the_language_and_ipa_phones(tmp_path, code):
    track = ipa_track(code)
    info = TrackInfo("fd16", 1, "tts", track.engine, track.transcript, "dialogue.wav", track.duration, language=code)
    markers = ipa_markers(track)
    path = write_track_layer(tmp_path / "track.usda", info, markers)
    track_read = composed(path)
    assert track_read.info == info
    assert track_read.info.language == code
    assert not track_read.orphans
    read = [c.marker for c in track_read.markers]
    assert [m.phonemes for m in read] == [m.phonemes for m in markers]
    assert [m.word for m in read] == [m.word for m in markers]
    assert track_read.info.transcript == LINES[code][0]


@pytest.mark.parametrize("code", sorted(LINES))
def test_ipa_markers_are_written_byte_for_byte_as_sdf_writes_them(tmp_path, monkeypatch, code):
    track = ipa_track(code)
    info = TrackInfo("fd16", 1, "tts", transcript=track.transcript, duration=track.duration, language=code)
    text_written = write_track_layer(tmp_path / "text.usda", info, ipa_markers(track)).read_text(encoding="utf-8")
    monkeypatch.setattr(usda_text, "with_children", lambda layer_text, children: None)
    sdf_written = write_track_layer(tmp_path / "sdf.usda", info, ipa_markers(track)).read_text(encoding="utf-8")
    assert text_written == sdf_written
    assert f'uniform token language = "{code}"' in text_written


def test_a_track_prim_without_a_language_reads_as_english(tmp_path):
    path = write_track_layer(tmp_path / "track.usda", TrackInfo("fd16", 1, "tts", duration=1.0, language="fr"), [])
    layer = Sdf.Layer.FindOrOpen(str(path))
    layer.GetPrimAtPath(TRACK_PRIM).RemoveProperty(layer.GetAttributeAtPath(TRACK_PRIM.AppendProperty("language")))
    layer.Save()
    assert "language" not in path.read_text()
    assert composed(path).info.language == DEFAULT_LANGUAGE
