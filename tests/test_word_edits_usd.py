"""Word edits in the shot's USD: stored phones, UsdFaceWordEdit records, moving words, groups and spans of markers.

Real shots spoken by espeak-ng ("Many boys need cold voluptuous advice.", reduction level 3) on disk; every
test edits its own copy and saves through the real bake.
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import pytest
from pxr import Sdf

from usdface.errors import EditConflictError, EditError
from usdface.pipeline import speak
from usdface.track import SILENCE, PhonemeSegment, PhonemeTrack
from usdface.usd.edits import MIN_DURATION_S, ShotEditor
from usdface.usd.layers import open_stage
from usdface.usd.shot import TRACK_PRIM, open_shot
from usdface.usd.track_prims import read_phones, read_track, read_word_edits, write_track_layer
from usdface.visemes.markers import markers_from_phonemes

LINE = "Many boys need cold voluptuous advice."


@pytest.fixture(scope="module")
def spoken(tmp_path_factory) -> Path:
    return speak(LINE, tmp_path_factory.mktemp("spoken") / "shot").parent


@pytest.fixture
def shot(spoken, tmp_path) -> Path:
    """A fresh copy of the spoken shot."""
    folder = tmp_path / "shot"
    shutil.copytree(spoken, folder)
    return folder / "shot.usda"


def _markers(editor: ShotEditor) -> dict[str, object]:
    return {c.marker.name: c.marker for c in editor.track().markers if c.active}


def _retimed(editor: ShotEditor, index: int, phonemes: dict[str, str], word: str) -> list[PhonemeSegment]:
    """The phones of word ``index`` again, some phonemes swapped, timed as before (what an aligner could find)."""
    start, end = editor.word_stretch(index)
    inside = [p for p in read_phones(editor.stage) if start <= (p.start + p.end) / 2 < end]
    return [replace(p, phoneme=phonemes.get(p.phoneme, p.phoneme), word=word, word_index=0) for p in inside if p.phoneme != SILENCE]


def _other_specs(layer: Sdf.Layer, leave_out: set[str]) -> str:
    """The edits layer's text without the track's children in ``leave_out`` and without the track's transcript."""
    copy = Sdf.Layer.CreateAnonymous(".usda")
    copy.TransferContent(layer)
    track = copy.GetPrimAtPath(TRACK_PRIM)
    if track is not None:
        for name in leave_out & set(track.nameChildren.keys()):
            del track.nameChildren[name]
        if "transcript" in track.properties:
            track.RemoveProperty(track.properties["transcript"])
    return copy.ExportToString()


def test_the_shot_stores_its_phones_and_they_cover_the_line(shot):
    stage = open_shot(shot)
    phones = read_phones(stage)
    composed = read_track(stage)
    assert phones[0].start == 0.0 and phones[-1].end == pytest.approx(composed.info.duration)
    assert all(a.end == pytest.approx(b.start) for a, b in zip(phones, phones[1:]))
    assert [p.word for p in phones if p.word_index == 3] == ["cold"] * 4
    assert [p.phoneme for p in phones if p.word_index == 3] == ["K", "OW", "L", "D"]
    assert {c.marker.confidence for c in composed.markers} == {1.0}  # spoken, so sure of every start


def test_replace_word_leaves_every_other_spec_byte_identical(shot):
    editor = ShotEditor(shot)
    editor.retime("w002_p01", duration=0.07)  # the word before the stretch
    editor.set_intensity("w004_p00", 0.5)  # the word after it
    editor.delete("w005_p01")
    editor.insert_viseme("AA", 0.3, 0.05, name="ins_AA", trim=True)
    editor.add_expression_key("blink", 1.5, 0.2)
    editor.save()
    before = editor.layer.ExportToString()
    start, end = editor.word_stretch(3)

    editor = ShotEditor(shot)
    done = editor.replace_word(3, "bold", _retimed(editor, 3, {"K": "B"}, "bold"))
    editor.save()
    after = editor.layer.ExportToString()

    assert done.word_indices == (3,) and done.edit == "e1_edit"
    assert {"w003_p00", "w003_p01", "w003_p02", "w003_p03"} <= set(done.removed)
    assert done.added and all(name.startswith("e1_") for name in done.added)
    changed = set(done.removed) | set(done.added) | {done.edit}
    assert after != before
    assert _other_specs(_layer_of(after), changed) == _other_specs(_layer_of(before), changed)
    composed = editor.track()
    word = [c.marker for c in composed.markers if c.active and c.marker.word_index == 3]
    assert {m.name for m in word} <= set(done.added) and {m.word for m in word} == {"bold"}
    assert min(m.start for m in word) == start and composed.info.transcript == "Many boys need bold voluptuous advice."
    assert composed.orphans == ()
    phones = read_phones(editor.stage)
    assert [p.phoneme for p in phones if p.word_index == 3] == ["B", "OW", "L", "D"]
    assert [p for p in phones if p.end <= start] == [p for p in read_phones(open_shot(shot)) if p.end <= start]
    (edit,) = read_word_edits(editor.stage)
    assert (edit.word_index, edit.old_text, edit.new_text, edit.start, edit.end) == (3, "cold", "bold", start, end)


def _layer_of(text: str) -> Sdf.Layer:
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.ImportFromString(text)
    return layer


def test_one_word_becoming_two_gives_the_second_a_fresh_index(shot):
    editor = ShotEditor(shot)
    start, end = editor.word_stretch(1)
    middle = (start + end) / 2
    segments = [PhonemeSegment("B", start, start + 0.05, "big", 7), PhonemeSegment("IH", start + 0.05, middle, "big", 7),
                PhonemeSegment("T", middle, middle + 0.05, "toys", 9), PhonemeSegment("OY", middle + 0.05, end - 0.03, "toys", 9),
                PhonemeSegment("Z", end - 0.03, end, "toys", 9)]
    done = editor.replace_word(1, "big toys", segments, pronunciation=("B", "IH", "G"))
    editor.save()
    assert done.word_indices == (1, 6)  # after every index the line has (0..5)
    composed = editor.track()
    assert composed.info.transcript == "Many big toys need cold voluptuous advice."
    assert {c.marker.word for c in composed.markers if c.active and c.marker.word_index == 6} == {"toys"}
    assert read_word_edits(editor.stage)[0].pronunciation == "B IH G"


def test_a_second_edit_of_the_same_word_replaces_the_first(shot):
    editor = ShotEditor(shot)
    first = editor.replace_word(3, "bold", _retimed(editor, 3, {"K": "B"}, "bold"))
    editor.save()
    editor = ShotEditor(shot)
    second = editor.replace_word(3, "gold", _retimed(editor, 3, {"B": "G"}, "gold"))
    editor.save()
    assert set(first.added) <= set(second.removed)
    assert [e.name for e in read_word_edits(editor.stage)] == ["e2_edit"]
    assert not [name for name in editor.layer.GetPrimAtPath(TRACK_PRIM).nameChildren.keys() if name.startswith("e1_")]
    assert [p.phoneme for p in read_phones(editor.stage) if p.word_index == 3] == ["G", "OW", "L", "D"]
    assert editor.track().info.transcript == "Many boys need gold voluptuous advice."


def test_replace_word_refuses_phones_outside_the_stretch_and_changes_nothing(shot, tmp_path):
    editor = ShotEditor(shot)
    start, end = editor.word_stretch(3)
    before = editor.layer.ExportToString()
    with pytest.raises(EditError, match="outside the word's stretch") as refused:
        editor.replace_word(3, "bold", [PhonemeSegment("B", start - 0.1, end, "bold", 0)])
    assert editor.layer.ExportToString() == before
    assert "--" not in str(refused.value) and str(tmp_path) not in str(refused.value)


def test_the_edits_markers_follow_the_track_made_again_with_other_options(shot):
    editor = ShotEditor(shot)
    editor.replace_word(3, "bold", _retimed(editor, 3, {"K": "B"}, "bold"))
    editor.save()
    alone = open_stage(editor.paths.track)  # the generated layer on its own
    generated, phones = read_track(alone).info, read_phones(alone)
    track = PhonemeTrack(phones, generated.duration, "tts")
    write_track_layer(editor.paths.track, replace(generated, viseme_set="fd16", reduction=1),
                      markers_from_phonemes(track, "fd16", 1), phones=phones)
    editor = ShotEditor(shot)
    made = editor.rederive_word_edits()
    editor.save()
    composed = editor.track()
    assert composed.info.reduction == 1 and composed.orphans == ()
    word = [c.marker for c in composed.markers if c.active and c.marker.word_index == 3]
    assert {m.name for m in word} == set(made)
    assert [m.phonemes for m in word] == [("B",), ("OW",), ("L", "D")]  # level 1 drops nothing and merges L D (LTD)


def test_move_word_keeps_durations_and_trims_or_is_refused(shot):
    editor = ShotEditor(shot)
    old = _markers(editor)
    editor.move_word(3, shift=0.1)
    with pytest.raises(EditError, match="overlap"):
        editor.save()  # w003_p02 now runs into w004_p00

    editor = ShotEditor(shot)
    moved = editor.move_word(3, shift=0.1, trim=True)
    editor.save()
    new = _markers(editor)
    assert set(moved) == {"w003_p00", "w003_p01", "w003_p02", "w003_p03"}
    for name in moved:
        assert new[name].start == pytest.approx(old[name].start + 0.1) and new[name].duration == old[name].duration
    assert new["w004_p00"].start == pytest.approx(new["w003_p02"].end) and new["w004_p00"].end == pytest.approx(old["w004_p00"].end)
    assert new["w002_p01"] == old["w002_p01"]

    editor = ShotEditor(shot)
    editor.move_word(3, start=old["w003_p00"].start + 0.1)
    assert _markers(editor)["w003_p00"].start == pytest.approx(new["w003_p00"].start)


def test_move_markers_moves_only_them_and_refuses_to_swallow_a_neighbour(shot, tmp_path):
    editor = ShotEditor(shot)
    old = _markers(editor)
    editor.move_markers(["w000_p01", "w000_p03"], 0.01, trim=True)
    new = _markers(editor)
    assert new["w000_p01"].start == pytest.approx(old["w000_p01"].start + 0.01)
    assert new["w000_p00"] == old["w000_p00"] and new["w001_p00"].start == pytest.approx(new["w000_p03"].end)
    editor.save()

    editor = ShotEditor(shot)
    with pytest.raises(EditError, match="w001_p01 would cover all of w000_p01") as refused:
        editor.move_markers(["w001_p01"], -0.2, trim=True)
    message = str(refused.value)
    assert "--" not in message and str(tmp_path) not in message and "trim" not in message.split(":")[0]
    with pytest.raises(EditError, match="outside the line"):
        editor.move_markers(["w005_p03"], 1.0)


def test_shift_range_moves_what_starts_in_it(shot):
    editor = ShotEditor(shot)
    old = _markers(editor)
    names = editor.shift_range(0.5, 1.1, 0.01)
    assert set(names) == {"w002_p00", "w002_p01", "w002_p02", "w003_p00", "w003_p01"}
    with pytest.raises(EditError, match="overlap"):
        editor.save()
    editor = ShotEditor(shot)
    editor.shift_range(0.5, 1.1, 0.01, trim=True)
    editor.save()
    new = _markers(editor)
    assert new["w003_p01"].start == pytest.approx(old["w003_p01"].start + 0.01)
    assert new["w003_p02"].start == pytest.approx(new["w003_p01"].end) and new["w003_p02"].end == pytest.approx(old["w003_p02"].end)
    assert new["w001_p02"] == old["w001_p02"]
    with pytest.raises(EditError, match="no marker starts within"):
        ShotEditor(shot).shift_range(2.441, 2.442, 0.001)


def test_an_insert_that_would_swallow_its_neighbour_fits_the_room_when_asked(shot):
    editor = ShotEditor(shot)
    at = _markers(editor)["w003_p02"]  # 24 ms long
    with pytest.raises(EditError, match="would cover all of w003_p02"):
        editor.insert_viseme("AA", at.start, 0.15, trim=True)
    editor = ShotEditor(shot)
    name = editor.insert_viseme("AA", at.start, 0.15, trim=True, fit=True)
    editor.save()
    markers = _markers(editor)
    assert markers[name].duration == pytest.approx(at.duration - MIN_DURATION_S)
    assert markers["w003_p02"].duration == pytest.approx(MIN_DURATION_S) and markers["w003_p02"].end == pytest.approx(at.end)


def test_a_shot_made_before_phones_were_stored_still_reads_and_edits(shot):
    layer = Sdf.Layer.FindOrOpen(str(shot.parent / "track.usda"))
    track = layer.GetPrimAtPath(TRACK_PRIM)
    for name in ("phones", "phoneStarts", "phoneEnds", "phoneWords", "phoneWordIndices", "phoneStresses", "phoneConfidences", "lexicon"):
        track.RemoveProperty(track.properties[name])
    for marker in track.nameChildren:
        marker.RemoveProperty(marker.properties["confidence"])
    layer.Save()
    editor = ShotEditor(shot)
    assert read_phones(editor.stage) == () and editor.track().info.lexicon == ""
    assert {c.marker.confidence for c in editor.track().markers} == {1.0}
    editor.move_word(2, shift=-0.005, trim=True)
    editor.save()


def test_orphans_are_reported_as_before_and_a_word_edit_is_none(shot):
    editor = ShotEditor(shot)
    editor.replace_word(3, "bold", _retimed(editor, 3, {"K": "B"}, "bold"))
    Sdf.CreatePrimInLayer(editor.layer, TRACK_PRIM.AppendChild("w099_p00")).SetInfo("active", False)
    orphans = editor.track().orphans
    assert [o.name for o in orphans] == ["w099_p00"]


@pytest.mark.parametrize(("name", "shift"), [("w003_p01", 0.02), ("w004_p04", -0.05), ("w001_p01", 0.05)])
def test_moving_one_marker_with_trim_writes_what_retime_with_trim_writes(shot, tmp_path, name, shift):
    other = tmp_path / "other"
    shutil.copytree(shot.parent, other)
    moving, retiming = ShotEditor(shot), ShotEditor(other / "shot.usda")
    moving.move_markers([name], shift, trim=True)
    retiming.retime(name, start=_markers(retiming)[name].start + shift, trim=True)
    assert moving.layer.ExportToString() == retiming.layer.ExportToString()


def test_an_insert_fitted_without_trimming_ends_where_the_next_marker_starts(shot, tmp_path):
    editor = ShotEditor(shot)
    gap_start = _markers(editor)["w003_p02"].end
    editor.delete("w003_p03")  # a dropped marker takes no room; deleting the next one leaves a gap to fill
    editor.retime("w004_p00", start=gap_start + 0.05, duration=0.03)
    name = editor.insert_viseme("AA", gap_start, 0.15, fit=True)
    assert _markers(editor)[name].duration == pytest.approx(0.05)
    editor.save()
    inside = _markers(editor)["w001_p01"]
    with pytest.raises(EditError, match="no room for a marker") as refused:
        ShotEditor(shot).insert_viseme("AA", inside.start + 0.01, 0.15, fit=True)
    assert "--" not in str(refused.value) and str(tmp_path) not in str(refused.value)


def test_a_conflict_is_told_without_the_shots_path(shot, tmp_path):
    editor = ShotEditor(shot)
    editor.delete("w001_p00")
    other = ShotEditor(shot)
    other.delete("w002_p00")
    other.save()
    with pytest.raises(EditConflictError, match="changed since it was read") as refused:
        editor.save()
    assert str(tmp_path) not in str(refused.value)


def test_phones_without_their_words_text_take_the_new_text_s(shot):
    editor = ShotEditor(shot)
    segments = [replace(p, word="", word_index=4 if p.phoneme in ("B", "OW") else 8) for p in _retimed(editor, 3, {"K": "B"}, "")]
    done = editor.replace_word(3, "bo ld", segments)
    assert done.word_indices == (3, 6)
    words = {c.marker.word_index: c.marker.word for c in editor.track().markers if c.active and c.marker.word_index in (3, 6)}
    assert words == {3: "bo", 6: "ld"}
