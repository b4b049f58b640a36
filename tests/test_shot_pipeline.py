"""End to end: text -> shot folder -> composed track -> baked weights, with edits.

Every check reopens the stage from disk. The line is spoken by the real
espeak-ng; reduction level 1 keeps all sixteen Flemming-Dobbs visemes so the
markers named in the checks (AA, MBP, FV) are on the track.
"""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest
from pxr import Sdf, Usd

from usdface.errors import EditError, OutputError, VisemeSetError
from usdface.pipeline import ShotOptions, speak, sync
from usdface.speech import synthesize
from usdface.testing import assert_stage_valid
from usdface.usd.bake import bake
from usdface.usd.edits import ShotEditor
from usdface.usd.shot import ANIM_PRIM, ShotPaths, open_shot
from usdface.usd.track_prims import read_phones, read_track

LINE = "Bob's father moved five boxes."
OPTIONS = ShotOptions(reduction=1, fps=24, seed=3)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """A shot made once per module; tests copy it before editing."""
    folder = tmp_path_factory.mktemp("shot")
    speak(LINE, folder, options=OPTIONS)
    return folder


@pytest.fixture
def shot(generated, tmp_path):
    folder = tmp_path / "shot"
    shutil.copytree(generated, folder)
    return ShotPaths(folder)


def _weights(paths: ShotPaths) -> tuple[list[str], np.ndarray]:
    stage = Usd.Stage.Open(str(paths.shot))
    anim = stage.GetPrimAtPath(ANIM_PRIM)
    channels = list(anim.GetAttribute("blendShapes").Get())
    attribute = anim.GetAttribute("blendShapeWeights")
    frames = [np.asarray(attribute.Get(t)) for t in attribute.GetTimeSamples()]
    return channels, np.stack(frames)


def _markers(paths: ShotPaths):
    composed = read_track(open_shot(paths.shot), generated_layer=str(paths.track.resolve()))
    return composed


def _first(composed, viseme: str):
    return next(c.marker for c in composed.markers if c.active and c.marker.viseme == viseme and c.marker.reduction != "dropped")


def _edit_viseme_by_hand(paths: ShotPaths, name: str, viseme: str) -> None:
    """Write an override of a marker's viseme into edits.usda as a person would, outside usdface."""
    layer = Sdf.Layer.FindOrOpen(str(paths.edits))
    layer.ImportFromString(
        f'#usda 1.0\nover "Shot" {{\n over "VisemeTrack" {{\n  over "{name}" {{\n   token viseme = "{viseme}"\n  }}\n }}\n}}\n'
    )
    layer.Save()


def test_shot_folder_layers_and_validity(shot):
    assert sorted(p.name for p in shot.folder.iterdir()) == sorted(
        ["shot.usda", "edits.usda", "anim.usdc", "track.usda", "face.usdc", "dialogue.wav"]
    )
    stage = assert_stage_valid(shot.shot)
    root = stage.GetRootLayer()
    assert list(root.subLayerPaths) == ["./edits.usda", "./anim.usdc", "./track.usda"]
    assert stage.GetTimeCodesPerSecond() == 24 and stage.GetFramesPerSecond() == 24
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/Shot")
    audio = stage.GetPrimAtPath("/Shot/Audio")
    assert audio.GetTypeName() == "SpatialAudio"
    assert audio.GetAttribute("auralMode").Get() == "nonSpatial"
    assert audio.GetAttribute("filePath").Get().path == "./dialogue.wav"
    composed = _markers(shot)
    assert composed.info.duration > 1.0
    assert stage.GetEndTimeCode() >= composed.info.duration * 24 - 1
    assert [c.marker.word for c in composed.markers if c.marker.word_index == 1][0].lower() == "father"


def test_weights_follow_the_markers(shot):
    channels, weights = _weights(shot)
    composed = _markers(shot)
    assert weights.shape[1] == len(channels) and weights.min() >= 0.0 and weights.max() <= 1.0
    for viseme in ("AA", "MBP", "FV"):
        marker = _first(composed, viseme)
        frames = range(int(np.floor(marker.start * 24)), int(np.ceil((marker.start + marker.duration) * 24)) + 1)
        assert max(weights[f, channels.index(viseme)] for f in frames) > 0.5, viseme


def test_every_bilabial_reaches_closure(shot):
    channels, weights = _weights(shot)
    column = channels.index("MBP")
    for entry in _markers(shot).markers:
        marker = entry.marker
        if marker.viseme != "MBP" or marker.reduction == "dropped":
            continue
        first = int(np.floor(marker.start * 24))
        last = int(np.ceil((marker.start + marker.duration) * 24))
        assert weights[first : last + 1, column].max() >= 0.99 * marker.intensity, marker.name


def test_deleting_a_marker_changes_the_weights_there(shot):
    marker = _first(_markers(shot), "AA")
    channels, before = _weights(shot)
    generated_text = shot.track.read_text()
    editor = ShotEditor(shot.shot)
    editor.delete(marker.name)
    editor.save()
    _, after = _weights(shot)
    frame = int(round((marker.start + marker.duration / 2) * 24))
    column = channels.index("AA")
    assert after[frame, column] < before[frame, column] - 0.2
    assert shot.track.read_text() == generated_text, "edits must not touch track.usda"
    assert f'over "{marker.name}"' in shot.edits.read_text()
    deleted = [c for c in _markers(shot).markers if c.marker.name == marker.name][0]
    assert not deleted.active and deleted.edited_in


def test_regenerating_keeps_edits_and_reports_orphans(shot, run_cli):
    marker = _first(_markers(shot), "FV")
    editor = ShotEditor(shot.shot)
    editor.retime(marker.name, duration=marker.duration * 0.5)
    editor.save()
    speak(LINE, shot.folder, options=OPTIONS)
    kept = [c for c in _markers(shot).markers if c.marker.name == marker.name][0]
    assert kept.marker.duration == pytest.approx(marker.duration * 0.5)

    speak("Hi.", shot.folder, options=OPTIONS)
    result = run_cli("track", str(shot.shot))
    names = [record["name"] for record in json.loads(result.stdout)]
    assert marker.name not in names
    assert f"orphaned edit: /Shot/VisemeTrack/{marker.name}" in result.stderr
    assert marker.name in shot.edits.read_text(), "orphaned edits are kept"


def test_overlapping_edit_is_refused_and_nothing_is_lost(shot):
    composed = _markers(shot)
    first, second = [c.marker for c in composed.markers if c.marker.reduction != "dropped"][1:3]
    edits_before = shot.edits.read_bytes()
    anim_before = shot.anim.read_bytes()
    editor = ShotEditor(shot.shot)
    editor.retime(second.name, start=first.start)
    with pytest.raises(EditError, match="overlap"):
        editor.save()
    assert shot.edits.read_bytes() == edits_before and shot.anim.read_bytes() == anim_before


def test_unknown_viseme_and_unknown_marker_are_clear_errors(shot):
    editor = ShotEditor(shot.shot)
    with pytest.raises(EditError, match="no marker named"):
        editor.delete("w999_p00")
    marker = _first(_markers(shot), "AA")
    editor.replace_viseme(marker.name, "NOT_A_VISEME")
    with pytest.raises(VisemeSetError, match="NOT_A_VISEME"):
        editor.save()


def test_a_person_editing_edits_usda_by_hand_is_honoured(shot):
    marker = _first(_markers(shot), "AA")
    _edit_viseme_by_hand(shot, marker.name, "MBP")
    result = bake(shot.shot)
    frame = int(round((marker.start + marker.duration / 2) * 24))
    assert result.weights[frame, list(result.channels).index("MBP")] > 0.5


def test_markers_just_written_are_read_back_only_where_a_layer_edits_them(shot):
    generated = [c.marker for c in _markers(shot).markers]
    marker = _first(_markers(shot), "AA")
    _edit_viseme_by_hand(shot, marker.name, "MBP")
    reference = bake(shot.shot)
    assert np.array_equal(bake(shot.shot, written=generated).weights, reference.weights)  # the edit is read, not the given AA
    other = _first(_markers(shot), "FV")
    swapped = [dataclasses.replace(m, viseme="MBP") if m.name == other.name else m for m in generated]
    assert not np.array_equal(bake(shot.shot, written=swapped).weights, reference.weights)  # an unedited one is taken as given


def test_audio_given_to_the_bake_is_used_only_when_it_is_the_tracks_file(shot, tmp_path):
    import soundfile

    from usdface.speech.audio import load_audio

    reference = bake(shot.shot).weights
    dialogue = load_audio(shot.dialogue)
    assert np.array_equal(bake(shot.shot, audio=dialogue).weights, reference)
    quiet = tmp_path / "quiet.wav"
    soundfile.write(str(quiet), np.asarray(dialogue.samples) * 1e-3 * np.linspace(0, 1, dialogue.samples.size), 16000)
    assert not np.array_equal(bake(shot.shot, audio=dataclasses.replace(load_audio(quiet), path=shot.dialogue)).weights, reference)
    assert np.array_equal(bake(shot.shot, audio=load_audio(quiet)).weights, reference)  # another file: the track's is read


def test_foreign_folder_and_file_outputs_are_refused(tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not a usdface shot"):
        speak("Hello.", foreign, options=OPTIONS)
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        speak("Hello.", blocker, options=OPTIONS)


def test_cli_track_json_and_tsv(shot, run_cli):
    records = json.loads(run_cli("track", str(shot.shot)).stdout)
    assert {"name", "viseme", "start", "duration", "phoneme", "word"} <= set(records[0])
    starts = [r["start"] for r in records]
    assert starts == sorted(starts)
    tsv = run_cli("track", str(shot.folder), "--format", "tsv").stdout.splitlines()
    assert tsv[0].split("\t")[:4] == ["name", "viseme", "start", "duration"]
    assert len(tsv) == len(records) + 1


@pytest.mark.slow
def test_cli_edit_commands_write_only_edits(shot, run_cli):
    marker = _first(_markers(shot), "AA")
    track_before = shot.track.read_bytes()
    run_cli("edit", "intensity", str(shot.shot), marker.name, "0.5")
    name = run_cli("edit", "expression", str(shot.shot), "smileClosed", "--start", "0.2", "--duration", "0.8").stdout.strip()
    assert shot.track.read_bytes() == track_before
    composed = _markers(shot)
    assert [c.marker.intensity for c in composed.markers if c.marker.name == marker.name] == [0.5]
    assert name in [key.name for key in composed.expressions]
    channels, weights = _weights(shot)
    assert weights[int(0.6 * 24), channels.index("smileClosed")] > 0.5
    bad = run_cli("edit", "retime", str(shot.shot), "no_such_marker", "--start", "1", check=False)
    assert bad.returncode == 65 and "no marker named" in bad.stderr


def test_the_evaluated_mouth_matches_the_viseme(shot):
    """Inside AA the lips part, inside M/B/P they meet, inside F/V the lower lip reaches the upper teeth."""
    from usdface.face import FaceEvaluator, FaceProbe

    stage = Usd.Stage.Open(str(shot.shot))
    evaluator = FaceEvaluator.from_stage(stage, "/Shot/Face")
    probe = FaceProbe.from_stage(stage, "/Shot/Face")
    composed = _markers(shot)
    neutral = evaluator.rest_points()
    neutral_gap = float(probe.lip_gap(neutral))
    neutral_teeth = float(probe.lower_lip_to_upper_teeth(neutral))

    def at_peak(viseme: str) -> dict:
        marker = _first(composed, viseme)
        channel = evaluator.channels.index(viseme)
        frames = np.arange(int(np.floor(marker.start * 24)), int(np.ceil((marker.start + marker.duration) * 24)) + 1)
        weights = evaluator.animation_weights(frames.astype(float))
        peak = frames[int(np.argmax(weights[:, channel]))]
        return {path: points[0] for path, points in evaluator.evaluate(evaluator.animation_weights([float(peak)])).items()}

    open_gap = float(probe.lip_gap(at_peak("AA")))
    closed_gap = float(probe.lip_gap(at_peak("MBP")))
    fv_teeth = float(probe.lower_lip_to_upper_teeth(at_peak("FV")))
    assert open_gap > neutral_gap + 0.5, (open_gap, neutral_gap)
    assert closed_gap < 0.15, closed_gap
    assert fv_teeth < 0.5 * neutral_teeth, (fv_teeth, neutral_teeth)


@pytest.mark.slow
@pytest.mark.needs_shared
def test_an_ict_head_is_driven_through_arkit_recipes(ict_dir, tmp_path):
    from usdface.face import import_ict, write_face_asset

    face = write_face_asset(import_ict(ict_dir, identity=3), tmp_path / "ict3.usdc")
    paths = ShotPaths(tmp_path / "ict_shot")
    speak(LINE, paths.folder, options=ShotOptions(reduction=1, fps=24, face=face, expressions=False))
    assert_stage_valid(paths.shot)
    channels, weights = _weights(paths)
    assert "jawOpen" in channels and "MBP" not in channels
    marker = _first(_markers(paths), "AA")
    frame = int(round((marker.start + marker.duration / 2) * 24))
    assert weights[frame, channels.index("jawOpen")] > 0.2


def test_retime_with_trim_shortens_the_neighbour(shot):
    baked = [c.marker for c in _markers(shot).markers if c.marker.reduction != "dropped"]
    first, second = baked[1], baked[2]
    editor = ShotEditor(shot.shot)
    editor.retime(first.name, duration=first.duration + second.duration / 2, trim=True)
    editor.save()
    after = {c.marker.name: c.marker for c in _markers(shot).markers}
    assert after[second.name].start == pytest.approx(first.start + first.duration + second.duration / 2)
    assert after[second.name].start + after[second.name].duration == pytest.approx(second.start + second.duration)
    editor = ShotEditor(shot.shot)
    with pytest.raises(EditError, match="cover all of"):
        editor.retime(first.name, duration=editor.duration - first.start, trim=True)
    with pytest.raises(EditError, match="within the line"):
        editor.retime(first.name, duration=5.0, trim=True)


@pytest.mark.slow
def test_sync_aligns_recorded_dialogue_and_references_the_original_file(generated, tmp_path, run_cli):
    recording = tmp_path / "takes" / "take1.wav"
    recording.parent.mkdir()
    shutil.copy(generated / "dialogue.wav", recording)
    out = tmp_path / "synced"
    run_cli("sync", str(recording), "--transcript", LINE, "-o", str(out), "--reduction", "1")
    paths = ShotPaths(out)
    stage = assert_stage_valid(paths.shot)
    assert stage.GetPrimAtPath("/Shot/Audio").GetAttribute("filePath").Get().path == "../takes/take1.wav"
    composed = _markers(paths)
    assert composed.info.source == "alignment"
    words = [c.marker.word.lower() for c in composed.markers if c.marker.word_index >= 0]
    assert list(dict.fromkeys(words)) == ["bob's", "father", "moved", "five", "boxes"]
    assert not (out / "dialogue.wav").exists()
    recognised = tmp_path / "recognised"
    run_cli("sync", str(recording), "-o", str(recognised))
    assert _markers(ShotPaths(recognised)).info.source == "recognition"


def test_inserting_a_marker_defines_it_in_edits_and_bakes_it(shot, run_cli):
    replaced = _first(_markers(shot), "FV")
    run_cli("edit", "delete", str(shot.shot), replaced.name)
    name = run_cli("edit", "insert", str(shot.shot), "AA", "--start", str(replaced.start), "--duration", str(replaced.duration)).stdout.strip()
    inserted = [c for c in _markers(shot).markers if c.marker.name == name][0]
    assert inserted.marker.reduction == "inserted" and inserted.edited_in
    assert f'def UsdFaceVisemeMarker "{name}"' in shot.edits.read_text()
    channels, weights = _weights(shot)
    frame = int(round((replaced.start + replaced.duration / 2) * 24))
    assert weights[frame, channels.index("AA")] > 0.3


def test_the_track_stores_its_phones_and_no_lexicon(shot):
    stage = open_shot(shot.shot)
    phones = read_phones(stage)
    markers = [c.marker for c in _markers(shot).markers]
    assert phones[0].start == 0.0 and phones[-1].end == pytest.approx(_markers(shot).info.duration)
    assert [p.phoneme for p in phones if p.word_index == 0] == ["B", "AA", "B", "Z"]
    assert {m.word_index for m in markers} == {p.word_index for p in phones}
    assert _markers(shot).info.lexicon == ""


def test_a_lexicon_is_used_and_the_entries_the_line_used_are_recorded(tmp_path):
    lexicon = tmp_path / "names.dict"
    lexicon.write_text(";;; the cast\nZYXTHOR  Z IH1 K S TH AO0 R\nQUILLAN  K W IH1 L AH0 N\n", encoding="utf-8")
    options = dataclasses.replace(OPTIONS, lexicon=lexicon)
    spoken = ShotPaths(tmp_path / "spoken")
    speak("Zyxthor moved.", spoken.folder, options=options)
    assert _markers(spoken).info.lexicon == "ZYXTHOR  Z IH1 K S TH AO0 R\n"
    assert [p.phoneme for p in read_phones(open_shot(spoken.shot)) if p.word_index == 0] == ["Z", "IH", "K", "S", "TH", "AO", "R"]
    recording = tmp_path / "take.wav"
    synthesize("Zicks thor moved.", out_wav=recording)
    synced = ShotPaths(tmp_path / "synced")
    sync(recording, synced.folder, transcript="Zyxthor moved.", options=options)
    assert _markers(synced).info.lexicon == "ZYXTHOR  Z IH1 K S TH AO0 R\n"
    said = [p.phoneme for p in read_phones(open_shot(synced.shot)) if p.word_index == 0]
    assert said == ["Z", "IH", "K", "S", "TH", "AO", "R"]
