"""Imports that make shots, Live Link Face curves as an animation layer, and the export/import commands."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import soundfile
from pxr import Sdf, Usd, UsdMedia, UsdSkel

from usdface import ShotOptions, interchange, speak
from usdface.interchange.livelink import CURVES, read_csv
from usdface.interchange.model import ShotTrack
from usdface.testing import assert_stage_valid
from usdface.usd.edits import ShotEditor
from usdface.usd.shot import ShotPaths

FIXTURES = Path(__file__).parent / "fixtures" / "interchange"


@pytest.fixture(scope="module")
def spoken(tmp_path_factory) -> Path:
    return speak("Hello world.", tmp_path_factory.mktemp("spoken") / "shot", options=ShotOptions(expressions=False))


def _baked(shot: Path) -> tuple[tuple[str, ...], np.ndarray]:
    stage = Usd.Stage.Open(str(shot))
    animation = UsdSkel.Animation(stage.GetPrimAtPath("/Shot/Face/Anim"))
    attribute = animation.GetBlendShapeWeightsAttr()
    return tuple(animation.GetBlendShapesAttr().Get()), np.stack([np.asarray(attribute.Get(f)) for f in attribute.GetTimeSamples()])


@pytest.mark.slow
def test_cli_imports_rhubarb_json_into_a_shot_with_its_audio(run_cli, spoken, tmp_path):
    audio = ShotPaths.of(spoken).dialogue
    out = tmp_path / "from_rhubarb"
    run_cli("import", str(FIXTURES / "rhubarb.json"), "--format", "rhubarb-json", "-o", str(out), "--audio", str(audio), "--no-expressions")
    stage = assert_stage_valid(out / "shot.usda")
    track = ShotTrack.from_shot(out)
    assert track.viseme_set == "rhubarb"
    assert [(round(m.start, 2), m.viseme) for m in track.markers][:3] == [(0.0, "X"), (0.05, "D"), (0.27, "C")]
    assert track.duration == pytest.approx(max(1.2, soundfile.info(str(audio)).duration))
    audio_prim = UsdMedia.SpatialAudio(stage.GetPrimAtPath("/Shot/Audio"))
    assert Path(audio_prim.GetFilePathAttr().Get().resolvedPath).samefile(audio)
    channels, weights = _baked(out / "shot.usda")
    assert weights.shape[0] == int(np.ceil(track.duration * 24)) + 1 and weights.max() > 0.3


def test_import_without_audio_writes_silence_and_uses_the_files_fps(tmp_path):
    shot = interchange.import_shot(FIXTURES / "papagayo.pgo", tmp_path / "pgo", options=ShotOptions(expressions=False))
    stage = assert_stage_valid(shot)
    assert stage.GetTimeCodesPerSecond() == 24
    silence, rate = soundfile.read(str(ShotPaths.of(shot).dialogue))
    assert len(silence) / rate == pytest.approx(30 / 24, abs=1e-3) and not np.any(silence)
    track = ShotTrack.from_shot(shot)
    assert track.viseme_set == "preston_blair" and [w.text for w in track.words()] == ["Hello", "world"]


def test_reimporting_into_a_shot_keeps_its_dialogue(spoken, tmp_path):
    folder = tmp_path / "shot"
    shutil.copytree(Path(spoken).parent, folder)
    dialogue = (folder / "dialogue.wav").read_bytes()
    cues = interchange.export(folder, tmp_path / "cues.tsv")  # a TSV names no sound file
    shot = interchange.import_shot(cues, folder, options=ShotOptions(expressions=False))
    assert (folder / "dialogue.wav").read_bytes() == dialogue
    assert Usd.Stage.Open(str(shot)).GetPrimAtPath("/Shot/Audio").GetAttribute("filePath").Get().path == "./dialogue.wav"


@pytest.mark.parametrize("name, format, viseme_set", [("azure.json", "azure", "sapi22"), ("polly.marks", None, "polly"), ("hello.TextGrid", None, "fd10")])
def test_vendor_streams_become_shots(tmp_path, name, format, viseme_set):
    shot = interchange.import_shot(FIXTURES / name, tmp_path / "shot", format=format, options=ShotOptions(expressions=False))
    assert_stage_valid(shot)
    track = ShotTrack.from_shot(shot)
    assert track.viseme_set == viseme_set and len(track.markers) > 5
    _, weights = _baked(shot)
    assert weights.max() > 0.2


@pytest.mark.slow
def test_cli_export_lists_formats_and_reports_bad_requests(run_cli, spoken, tmp_path):
    listing = run_cli("export", "--list").stdout
    for name in ("rhubarb-tsv", "papagayo", "moho", "textgrid", "azure", "polly", "livelink", "gltf", "srt", "webvtt"):
        assert name in listing
    written = run_cli("export", str(spoken), "-o", str(tmp_path / "line.tsv")).stdout.strip()
    assert Path(written).read_text().startswith("0.00\tX")
    written = run_cli("export", str(spoken), "-o", str(tmp_path / "line.json")).stdout.strip()  # only Rhubarb exports .json
    assert '"mouthCues"' in Path(written).read_text()
    failed = run_cli("export", str(spoken), "-o", str(tmp_path / "line.txt"), check=False)
    assert failed.returncode != 0 and "give --format" in failed.stderr and "Traceback" not in failed.stderr
    assert not (tmp_path / "line.txt").exists()
    failed = run_cli("import", str(FIXTURES / "azure.json"), "-o", str(tmp_path / "shot"), check=False)
    assert failed.returncode != 0 and "fits rhubarb-json, azure, polly" in failed.stderr


@pytest.fixture(scope="module")
def ict_shot(ict_dir, tmp_path_factory) -> Path:
    from usdface.face import import_ict, write_face_asset

    base = tmp_path_factory.mktemp("livelink")
    face = write_face_asset(import_ict(ict_dir, identity=3), base / "ict3.usdc")
    return speak("Map it.", base / "shot", options=ShotOptions(fps=30, face=face))


@pytest.mark.slow
def test_livelink_export_carries_the_baked_arkit_weights(ict_shot, tmp_path):
    out = interchange.export(ict_shot, tmp_path / "take.csv")
    header = out.read_text().splitlines()[0].split(",")
    assert header[:3] == ["Timecode", "BlendShapeCount", "EyeBlinkLeft"] and header[2:54] == list(CURVES) and len(header) == 63
    assert read_csv(out).times[1] == pytest.approx(1 / 60)  # under a second: Live Link Face's 60 fps
    captured = read_csv(out, default_rate=30)
    channels, weights = _baked(ict_shot)
    assert captured.weights.shape == (weights.shape[0], 52)
    np.testing.assert_allclose(captured.times, np.arange(weights.shape[0]) / 30, atol=1e-9)
    jaw = captured.names.index("jawOpen")
    np.testing.assert_allclose(captured.weights[:, jaw], weights[:, channels.index("jawOpen")], atol=1e-5)
    smile = captured.names.index("mouthSmileLeft")
    np.testing.assert_allclose(captured.weights[:, smile], weights[:, channels.index("mouthSmile_L")], atol=1e-5)
    assert captured.weights[:, jaw].max() > 0.1


def test_livelink_export_of_the_builtin_head_is_what_an_arkit_head_bakes(ict_shot, tmp_path):
    builtin = speak("Map it.", tmp_path / "builtin", options=ShotOptions(fps=30))
    on_builtin = read_csv(interchange.export(builtin, tmp_path / "builtin.csv"), default_rate=30)
    on_ict = read_csv(interchange.export(ict_shot, tmp_path / "ict.csv"), default_rate=30)
    assert on_builtin.names == on_ict.names and on_builtin.weights.shape == on_ict.weights.shape
    assert on_builtin.weights[:, on_builtin.names.index("jawOpen")].max() > 0.1
    np.testing.assert_allclose(on_builtin.weights, on_ict.weights, atol=1e-5)


def test_livelink_capture_becomes_an_animation_layer(ict_shot, tmp_path):
    shutil.copytree(ict_shot.parent.parent, tmp_path / "copy")  # the face asset beside the shot too
    copy = tmp_path / "copy" / "shot"
    captured = read_csv(FIXTURES / "livelink.csv")
    np.testing.assert_allclose(captured.times, np.arange(6) * 2 / 60)
    interchange.import_shot(FIXTURES / "livelink.csv", copy)
    stage = assert_stage_valid(copy / "shot.usda")
    channels, weights = _baked(copy / "shot.usda")
    jaw = weights[:, channels.index("jawOpen")]
    expected = np.interp(np.arange(weights.shape[0]) / 30, captured.times, captured.weights[:, captured.names.index("jawOpen")])
    np.testing.assert_allclose(jaw, expected, atol=1e-6)
    puff = [c for c in channels if c.startswith("cheekPuff")]
    assert puff and np.allclose(weights[:, [channels.index(c) for c in puff]], 0.2, atol=1e-6)
    # the layer sits in edits.usda; anim.usdc (the bake) is untouched underneath
    assert list(Sdf.Layer.FindOrOpen(str(copy / "edits.usda")).subLayerPaths) == ["./livelink.usdc"]
    _, baked = _baked(ict_shot)
    anim_layer = Sdf.Layer.FindOrOpen(str(copy / "anim.usdc"))
    np.testing.assert_array_equal(np.asarray(anim_layer.QueryTimeSample("/Shot/Face/Anim.blendShapeWeights", 1)), baked[1])
    assert stage.GetPrimAtPath("/Shot/Face/Anim")


def test_word_spans_stay_in_time_order_after_a_word_is_moved(tmp_path):
    shot = speak("Bob and Pam met by the palm bay.", tmp_path / "shot", options=ShotOptions(expressions=False))
    editor = ShotEditor(shot)
    editor.move_word(3, shift=0.015, trim=True)  # onto the dropped marker of the word before it
    editor.save()
    words = ShotTrack.from_shot(shot).words()
    assert [w.text for w in words] == ["bob", "and", "pam", "met", "by", "the", "palm", "bay"]
    assert all(a.end <= b.start for a, b in zip(words, words[1:]))
    grid = interchange.adapter("textgrid").export_bytes(ShotPaths.of(shot).folder).decode()
    assert grid.count('text = "met"') == 1
