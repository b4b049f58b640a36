"""Lip-sync interchange formats: hand-written fixtures import as expected, shots round-trip within the format's time base."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import srt
import webvtt

from usdface import ShotOptions, interchange, speak, sync
from usdface.errors import InputFileError, PhonemeError
from usdface.interchange.model import Cue, ShotTrack, cues_of
from usdface.interchange.registry import FormatError, resolve
from usdface.visemes import sets

FIXTURES = Path(__file__).parent / "fixtures" / "interchange"
LINE = "Hello there, Mike. Move the blue map."


@pytest.fixture(scope="module")
def shot(tmp_path_factory) -> Path:
    return speak(LINE, tmp_path_factory.mktemp("interchange") / "shot", options=ShotOptions(fps=30, reduction=3, expressions=False))


@pytest.fixture(scope="module")
def track(shot) -> ShotTrack:
    return ShotTrack.from_shot(shot)


def viseme_at(cues: list[Cue], time: float) -> str:
    for cue in cues:
        if cue.start <= time < cue.end:
            return cue.viseme
    return cues[-1].viseme if cues and time >= cues[-1].end else ""


def assert_same_timeline(reference: list[Cue], imported: list[Cue], tolerance: float) -> None:
    """The same viseme at every instant that is more than ``tolerance`` from a boundary of either side."""
    boundaries = np.array(sorted({c.start for c in reference} | {c.end for c in reference} | {c.start for c in imported}))
    end = max(c.end for c in reference)
    checked = 0
    for time in np.arange(0.0, end, 0.002):
        if np.min(np.abs(boundaries - time)) <= tolerance:
            continue
        checked += 1
        assert viseme_at(imported, time) == viseme_at(reference, time), f"at {time:.3f} s"
    assert checked > 0.2 * end / 0.002  # a good part of the line was compared
    # every reference change is in the import within the tolerance
    for cue in reference:
        if cue.end - cue.start > 2 * tolerance:
            assert any(abs(c.start - cue.start) <= tolerance + 1e-9 and c.viseme == cue.viseme for c in imported), cue


# -- fixtures written from each format's documentation ---------------------------------------------

RHUBARB_CUES = [(0.0, 0.05, "X"), (0.05, 0.27, "D"), (0.27, 0.31, "C"), (0.31, 0.43, "B"), (0.43, 0.47, "X"),
                (0.47, 0.58, "G"), (0.58, 0.72, "H"), (0.72, 0.80, "A"), (0.80, 0.93, "E"), (0.93, 1.05, "F")]


@pytest.mark.parametrize("name, format, duration", [("rhubarb.tsv", None, 1.05), ("rhubarb.json", "rhubarb-json", 1.2), ("rhubarb.xml", None, 1.2)])
def test_rhubarb_fixtures_import_as_their_cues(name, format, duration):
    imported = interchange.import_track(FIXTURES / name, format)
    assert imported.viseme_set == "rhubarb" and imported.duration == pytest.approx(duration)
    got = [(round(m.start, 6), round(m.end, 6), m.viseme) for m in imported.markers]
    expected = RHUBARB_CUES + ([(1.05, 1.2, "X")] if duration > 1.05 else [])
    assert got == [(round(a, 6), round(b, 6), v) for a, b, v in expected]
    assert imported.audio is None  # the file it names is not here
    assert len({m.name for m in imported.markers}) == len(imported.markers)


def test_papagayo_fixture_imports_words_and_mouths_at_its_fps():
    imported = interchange.import_track(FIXTURES / "papagayo.pgo")
    assert imported.viseme_set == "preston_blair" and imported.fps == 24 and imported.duration == pytest.approx(30 / 24)
    speech = [m for m in imported.markers if m.viseme != "rest"]
    assert [(m.word, m.viseme, round(m.start * 24), round(m.end * 24)) for m in speech] == [
        ("Hello", "etc", 2, 4), ("Hello", "E", 4, 7), ("Hello", "L", 7, 9), ("Hello", "O", 9, 12),
        ("world", "WQ", 14, 17), ("world", "E", 17, 21), ("world", "L", 21, 23), ("world", "etc", 23, 26),
    ]
    assert [m.name for m in speech][:2] == ["w000_p00", "w000_p01"]
    assert imported.transcript == "Hello world"


def test_textgrid_fixture_imports_phonemes_with_words():
    imported = interchange.import_track(FIXTURES / "hello.TextGrid")
    track = imported.phonemes
    assert track is not None and track.duration == pytest.approx(1.0) and track.source == "manual"
    assert [(s.phoneme, s.word) for s in track.speech()] == [
        ("HH", "hello"), ("AH", "hello"), ("L", "hello"), ("OW", "hello"), ("W", "world"), ("ER", "world"), ("L", "world"), ("D", "world"),
    ]
    assert track.speech()[3].stress == 1 and track.speech()[4].start == pytest.approx(0.42)
    assert track.words() == ["hello", "world"]


def test_azure_fixture_imports_sapi_visemes_from_ticks():
    imported = interchange.import_track(FIXTURES / "azure.json", "azure")
    assert imported.viseme_set == "sapi22" and imported.duration == pytest.approx(0.9)
    got = [(m.viseme, round(m.start, 4)) for m in imported.markers]
    assert got[:3] == [("sapi00", 0.0), ("sapi12", 0.1), ("sapi04", 0.1625)]
    assert got[-2:] == [("sapi19", 0.7), ("sapi00", 0.7875)]


def test_polly_fixture_imports_visemes_with_their_words():
    imported = interchange.import_track(FIXTURES / "polly.marks")
    assert imported.viseme_set == "polly" and imported.transcript == "Mary had a little lamb"
    by_word = {}
    for marker in imported.markers:
        by_word.setdefault(marker.word, []).append(marker.viseme)
    assert by_word["Mary"] == ["p", "E", "r", "i"]
    assert by_word["a"] == ["schwa"]  # Polly's "@"
    assert by_word["little"] == ["t", "i", "t"]  # the two touching t marks are one
    assert imported.markers[1].start == pytest.approx(0.006)


def test_bad_files_are_clear_errors(tmp_path):
    broken = tmp_path / "cues.tsv"
    broken.write_text("0.00\tX\n0.10\tQ\n")
    with pytest.raises(InputFileError, match="not a Rhubarb mouth shape"):
        interchange.import_track(broken)
    ipa = tmp_path / "ipa.TextGrid"
    ipa.write_text((FIXTURES / "hello.TextGrid").read_text().replace('"HH"', '"h"'))
    with pytest.raises(PhonemeError, match="not ARPAbet"):
        interchange.import_track(ipa)
    with pytest.raises(FormatError, match="fits rhubarb-json, azure, polly"):
        resolve(tmp_path / "x.json", None, "import")
    with pytest.raises(FormatError, match="import-only"):
        resolve(tmp_path / "x.json", "azure", "export")
    with pytest.raises(InputFileError, match="no file"):
        interchange.import_track(tmp_path / "missing.tsv")
    events = tmp_path / "events.json"
    events.write_text(json.dumps([{"AudioOffset": 5, "VisemeId": 30}]))
    with pytest.raises(InputFileError, match="not 0-21"):
        interchange.import_track(events, "azure")


# -- round trips ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["line.tsv", "line.json", "line.xml"])
def test_rhubarb_round_trip_within_a_centisecond(shot, track, tmp_path, name):
    out = interchange.export(shot, tmp_path / name, "rhubarb-json" if name.endswith("json") else None)
    imported = interchange.import_track(out, "rhubarb-json" if name.endswith("json") else None)
    assert_same_timeline(track.cues("rhubarb"), cues_of(imported.markers), 0.01)
    assert {m.viseme for m in imported.markers} <= set("ABCDEFGHX")


def test_rhubarb_basic_shapes_use_the_documented_stand_ins(track):
    from usdface.interchange.rhubarb import to_tsv

    values = {line.split("\t")[1] for line in to_tsv(track, extended="").splitlines()}
    assert values <= set("ABCDEF")


def test_papagayo_round_trip_within_a_frame(shot, track, tmp_path):
    out = interchange.export(shot, tmp_path / "line.pgo")
    imported = interchange.import_track(out)
    assert imported.fps == track.fps == 30
    from usdface.interchange.model import fill_rest, merge_repeats

    # A Papagayo word holds its last mouth to the word's end, through a dropped marker there.
    reference: list[Cue] = []
    for m in track.all_markers:
        viseme = sets.convert(m.viseme, track.viseme_set, "preston_blair")
        if m.is_dropped:
            viseme = reference[-1].viseme if reference and reference[-1].word_index == m.word_index else None
        if viseme and viseme != "rest":
            reference.append(Cue(max(m.start, reference[-1].end if reference else 0.0), m.end, viseme, m.word, m.word_index))
    reference = fill_rest(merge_repeats(reference), "rest", track.duration)
    assert_same_timeline(reference, cues_of(imported.markers), 1.0 / 30 + 1e-6)
    assert [w.text for w in track.words()] == list(dict.fromkeys(m.word for m in imported.markers if m.word))


def test_moho_switch_data_follows_the_mouths_frame_by_frame(shot, track, tmp_path):
    out = interchange.export(shot, tmp_path / "line.dat")
    lines = out.read_text().splitlines()
    assert lines[0] == "MohoSwitch1" and lines[1].startswith("1 ")
    keys = [(int(f), mouth) for f, mouth in (line.split() for line in lines[1:])]
    assert all(a[0] < b[0] for a, b in zip(keys, keys[1:]))
    # the closing rest line is on the end's frame (or the one after the last key)
    assert keys[-1] == (max(1 + int(30 * track.duration), keys[-2][0] + 1), "rest")
    keys = keys[:-1]
    assert all(a[1] != b[1] for a, b in zip(keys, keys[1:]))
    imported = [Cue((f - 1) / 30, (keys[i + 1][0] - 1) / 30 if i + 1 < len(keys) else track.duration, m) for i, (f, m) in enumerate(keys)]
    assert_same_timeline(track.cues("preston_blair"), imported, 1.0 / 30 + 1e-6)


# Written by Rhubarb Lip Sync 1.14.0 (built from its v1.14.0 source) for a line spoken by espeak-ng 1.51:
#   espeak-ng -w dialogue.wav "Peter picked a peck of pickled peppers, but the fish were very thin and chewy."
#   rhubarb -q -r phonetic -f json -o rhubarb_moho.json dialogue.wav
#   rhubarb -q -r phonetic -f dat -o rhubarb_moho.dat dialogue.wav
#   rhubarb -q -r phonetic -f dat --datUsePrestonBlair -o rhubarb_moho_preston_blair.dat dialogue.wav
#   rhubarb -q -r phonetic -f dat --datFrameRate 30 --datUsePrestonBlair -o rhubarb_moho_preston_blair_30fps.dat dialogue.wav
# Rhubarb's acoustic model was the PocketSphinx en-us model of its source tree in place of
# cmusphinx-en-us-5.2: that changes which cues it finds, not how it writes them. The .dat files are
# as Rhubarb wrote them; in the JSON only the soundFile (Rhubarb writes it absolute) was edited to
# "dialogue.wav", and the WAV is not kept. They hold a cue that starts on the frame of the cue
# before (B at 0.02 s, frame 1), and at 30 fps a time Rhubarb's arithmetic puts a frame early
# (4.10 s, frame 123).
RHUBARB_DAT = [(24, "rhubarb_moho.dat", "rhubarb"), (24, "rhubarb_moho_preston_blair.dat", "preston_blair"),
               (30, "rhubarb_moho_preston_blair_30fps.dat", "preston_blair")]


@pytest.mark.parametrize("fps, name, mouths", RHUBARB_DAT)
def test_moho_export_of_rhubarb_cues_is_the_file_rhubarb_writes(tmp_path, fps, name, mouths):
    from usdface.interchange.moho import to_dat

    shot = interchange.import_shot(FIXTURES / "rhubarb_moho.json", tmp_path / "shot", format="rhubarb-json",
                                   options=ShotOptions(fps=fps, expressions=False))
    expected = (FIXTURES / name).read_bytes()
    assert to_dat(ShotTrack.from_shot(shot), mouths).encode() == expected
    if mouths == "preston_blair":  # the registry's export is the Preston Blair file
        assert interchange.export(shot, tmp_path / "line.dat").read_bytes() == expected


def test_moho_frames_are_counted_as_rhubarb_counts_them():
    from usdface.interchange.moho import frame_number

    assert [frame_number(t, 24) for t in (0.0, 0.02, 0.05, 1 / 24, 0.25, 4.36)] == [1, 1, 2, 2, 7, 105]
    assert frame_number(4.10, 30) == 123  # 30 * 4.1 is 122.99999999999999 in binary floating point, as in Rhubarb
    # frame-aligned times off Rhubarb's time base keep their frame (30 * (245 / 30) is 244.99999999999997)
    off_base = [k for k in range(600) if k % 3]
    assert [frame_number(k / 30, 30) for k in off_base] == [k + 1 for k in off_base]


def test_textgrid_round_trip(shot, track, tmp_path):
    from usdface.interchange.textgrid import phone_intervals

    out = interchange.export(shot, tmp_path / "line.TextGrid")
    imported = interchange.import_track(out).phonemes
    assert [(round(s.start, 6), round(s.end, 6), s.phoneme) for s in imported.speech()] == phone_intervals(track)
    assert imported.words() == [w.text for w in track.words()]
    starts = np.array([s.start for s in imported.segments])
    for marker in track.markers:  # every baked marker starts on a phone boundary
        assert np.min(np.abs(starts - marker.start)) < 1e-5 or marker.phonemes == ("SIL",)
    again = tmp_path / "again"
    shot2 = interchange.import_shot(out, again, options=ShotOptions(fps=30, reduction=3, expressions=False))
    assert [m.viseme for m in ShotTrack.from_shot(shot2).markers] == [m.viseme for m in track.markers]


def test_captions_carry_the_words_at_their_times(shot, track, tmp_path):
    words = track.words()
    subtitles = list(srt.parse(interchange.export(shot, tmp_path / "line.srt").read_text()))
    assert " ".join(s.content for s in subtitles) == LINE  # spelled as the transcript writes them
    assert subtitles[0].start.total_seconds() == pytest.approx(words[0].start, abs=1e-3)
    assert subtitles[-1].end.total_seconds() == pytest.approx(words[-1].end, abs=1e-3)
    assert len(subtitles) == 2  # the pause after "Mike." starts a new caption
    captions = webvtt.read(str(interchange.export(shot, tmp_path / "line.vtt")))
    assert [c.text for c in captions] == [s.content for s in subtitles]
    assert [c.start for c in captions] == [f"00:00:{s.start.total_seconds():06.3f}" for s in subtitles]


def test_captions_follow_the_transcript_when_spoken_words_differ():
    from usdface.interchange.captions import as_written
    from usdface.interchange.model import Word

    spoken = [Word("bob", 0.0, 0.3, 0), Word("of", 0.4, 0.6, 1), Word("valley", 0.6, 1.0, 2)]
    folded = as_written(spoken, "Bob, of the valley.")
    assert [w.text for w in folded] == ["Bob,", "of the", "valley."]
    assert [(w.start, w.end) for w in folded] == [(w.start, w.end) for w in spoken]
    numbers = as_written([Word("room", 0.0, 0.2, 0), Word("twenty", 0.2, 0.5, 1), Word("three", 0.5, 0.8, 2)], "Room 23!")
    assert [(w.text, w.start, w.end) for w in numbers] == [("Room", 0.0, 0.2), ("23!", 0.2, 0.8)]
    assert [w.text for w in as_written(spoken, "Something else entirely here")] == ["bob", "of", "valley"]
    assert [w.text for w in as_written(spoken[1:], "Oh, of valley")] == ["Oh, of", "valley"]


def test_a_line_with_a_folded_word_is_captioned_as_written(tmp_path):
    line = "Bob, pop up a map of the valley."
    folder = speak(line, tmp_path / "shot", options=ShotOptions(expressions=False))
    subtitles = list(srt.parse(interchange.export(folder, tmp_path / "line.srt").read_text()))
    assert " ".join(s.content for s in subtitles) == line


def test_speak_and_sync_keep_every_word_for_papagayo_and_textgrid(tmp_path):
    line = "a map of the moon"
    spoken = speak(line, tmp_path / "spoken", options=ShotOptions(expressions=False))
    synced = sync(spoken.parent / "dialogue.wav", tmp_path / "synced", transcript=line, options=ShotOptions(expressions=False))
    for shot in (spoken, synced):
        assert [w.text for w in ShotTrack.from_shot(shot).words()] == line.split()
        textgrid = interchange.export(shot, tmp_path / f"{shot.parent.name}.TextGrid").read_text()
        assert [label for label in re.findall(r'text = "([^"]*)"', textgrid) if label][:5] == line.split()
        papagayo = interchange.export(shot, tmp_path / f"{shot.parent.name}.pgo").read_text()
        assert "\n\t\t\tthe " in papagayo


def test_livelink_export_of_a_face_without_arkit_shapes_goes_through_the_arkit_recipes(shot, track, tmp_path):
    from usdface.interchange.livelink import CURVES, read_csv

    out = interchange.export(shot, tmp_path / "line.csv")  # the built-in head: fd16 viseme shapes, no ARKit names
    assert out.read_text().splitlines()[0].split(",")[2:54] == list(CURVES)
    captured = read_csv(out, default_rate=30)
    curve = {name: captured.weights[:, number] for number, name in enumerate(captured.names)}
    assert captured.weights.shape[0] == int(np.ceil(track.duration * 30)) + 1

    def peak(name: str, marker) -> float:
        return float(curve[name][int(np.floor(marker.start * 30)):int(np.ceil((marker.start + marker.duration) * 30)) + 1].max())

    closed = [m for m in track.markers if m.viseme == "MBP"]
    opened = [m for m in track.markers if m.viseme in ("O", "EHSZ")]
    assert closed and opened
    assert all(peak("mouthPressLeft", m) > 0.5 and peak("mouthPressRight", m) > 0.5 for m in closed)  # every M, B, P closes
    assert all(peak("jawOpen", m) > 0.15 for m in opened)
    assert not curve["eyeBlinkLeft"].any()  # no expression keys on this shot
