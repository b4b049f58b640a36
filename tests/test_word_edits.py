"""Word edits end to end: a word retyped, re-pronounced or moved, a span shifted, the track derived with other options.

The recorded line is espeak-ng's WAV synced with a transcript that has one
word wrong ("nine" for the "five" it says), so retyping that word is the
correction a person makes. Every check reopens the shot from disk, and
compares what must not change (the other prim specs of ``edits.usda``, the
markers outside the word's stretch) as it was before the edit.
"""

from __future__ import annotations

import logging
import shutil

import numpy as np
import pytest
import soundfile
from pxr import Sdf, UsdMedia

from usdface.cli import run
from usdface.errors import AudioError, EditError
from usdface.pipeline import ShotOptions, edited_audio, speak, sync
from usdface.rework import rederive, retype_word
from usdface.speech import synthesize
from usdface.usd.edits import ShotEditor
from usdface.usd.shot import AUDIO_PRIM, TRACK_PRIM, ShotPaths, open_shot
from usdface.usd.track_prims import read_phones, read_track, write_track_layer
from usdface.visemes import viseme_set
from usdface.visemes.sets import convert

SAID = "Bob's father moved five boxes."
TYPED = "Bob's father moved nine boxes."
WRONG = 3  # the word_index of "nine"
OPTIONS = ShotOptions(reduction=1, seed=3)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A recorded shot (the WAV synced with the wrong transcript), an espeak-ng shot and a flite shot, made once."""
    root = tmp_path_factory.mktemp("made")
    wav = root / "take.wav"
    synthesize(SAID, out_wav=wav)
    sync(wav, root / "recorded", transcript=TYPED, options=OPTIONS)
    speak(TYPED, root / "spoken", options=OPTIONS)
    speak(TYPED, root / "flite", engine="flite", options=OPTIONS)
    return root


def _copy(made, name, tmp_path) -> ShotPaths:
    shutil.copytree(made / name, tmp_path / name)
    if name == "recorded":
        shutil.copy(made / "take.wav", tmp_path / "take.wav")  # the shot refers to it as ../take.wav
    return ShotPaths(tmp_path / name)


@pytest.fixture
def recorded(made, tmp_path):
    return _copy(made, "recorded", tmp_path)


@pytest.fixture
def spoken(made, tmp_path):
    return _copy(made, "spoken", tmp_path)


def _composed(paths: ShotPaths):
    return read_track(open_shot(paths.shot), generated_layer=str(paths.track.resolve()))


def _spec_texts(paths: ShotPaths) -> dict[str, str]:
    """Each prim spec of ``edits.usda`` on its own (its metadata and properties, not its children) as usda text, by path."""
    layer = Sdf.Layer.OpenAsAnonymous(str(paths.edits))
    texts = {}

    def visit(path: Sdf.Path) -> None:
        if path.IsPrimPath():
            copy = Sdf.Layer.CreateAnonymous(".usda")
            Sdf.CreatePrimInLayer(copy, path)
            Sdf.CopySpec(layer, path, copy, path)
            spec = copy.GetPrimAtPath(path)
            for child in list(spec.nameChildren):
                del spec.nameChildren[child.name]
            texts[str(path)] = copy.ExportToString().partition("\n")[2]

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return texts


def _with_other_edits(paths: ShotPaths) -> None:
    """Edits elsewhere on the line that a word edit must leave as they are."""
    editor = ShotEditor(paths.shot)
    first = next(c.marker for c in editor.track().markers if c.marker.word_index == 0 and c.marker.reduction != "dropped")
    editor.set_intensity(first.name, 0.5)
    editor.add_expression_key("smileClosed", 0.1, 0.4, name="key_smile")
    editor.save()


def _played(paths: ShotPaths) -> str:
    """The file ``/Shot/Audio`` plays, as its filePath names it."""
    stage = open_shot(paths.shot)
    return stage.GetPrimAtPath(AUDIO_PRIM).GetAttribute(UsdMedia.Tokens.filePath).Get().path


def _outside(composed, start: float, end: float):
    return {c.marker.name: (c.marker, c.active) for c in composed.markers
            if c.marker.start + c.marker.duration <= start + 1e-9 or c.marker.start >= end - 1e-9}


def test_retyped_word_changes_only_its_stretch(recorded):
    _with_other_edits(recorded)
    before, specs, generated = _composed(recorded), _spec_texts(recorded), recorded.track.read_bytes()
    phones_before = read_phones(open_shot(recorded.shot))
    editor = ShotEditor(recorded.shot)
    start, end = editor.word_stretch(WRONG)
    replaced = retype_word(editor, WRONG, text="five")
    editor.save()
    after = _composed(recorded)
    assert after.info.transcript == "bob's father moved five boxes"
    word = [c.marker for c in after.markers if c.active and c.marker.word_index in replaced.word_indices]
    assert [p for m in word for p in m.phonemes] == ["F", "AY", "V"] and {m.name for m in word} <= set(replaced.added)
    assert all(start - 1e-9 <= m.start and m.start + m.duration <= end + 1e-9 for m in word)
    assert _outside(after, start, end) == _outside(before, start, end)
    now = _spec_texts(recorded)
    changed = {path.rsplit("/", 1)[-1] for path, text in now.items() if specs.get(path) != text}
    assert changed == {TRACK_PRIM.name, replaced.edit, *replaced.removed, *replaced.added}  # the transcript, the record, the stretch
    assert all(now[path] == text for path, text in specs.items() if path.rsplit("/", 1)[-1] not in changed)
    phones = read_phones(open_shot(recorded.shot))
    assert [p.phoneme for p in phones if start <= p.start < end and not p.is_silence] == ["F", "AY", "V"]
    assert [p for p in phones if p.end <= start or p.start >= end] == [p for p in phones_before if p.end <= start or p.start >= end]
    assert recorded.track.read_bytes() == generated


def test_pronunciation_is_used_and_stored_in_the_lexicon(recorded, tmp_path, capsys):
    lexicon = tmp_path / "names.dict"
    assert run(["edit", "word", str(recorded.folder), str(WRONG), "--text", "fyve", "--phonemes", "F AY V",
                "--lexicon", str(lexicon)]) == 0
    word = [c.marker for c in _composed(recorded).markers if c.active and c.marker.word == "fyve"]
    assert [p for m in word for p in m.phonemes] == ["F", "AY", "V"]
    assert "FYVE" in lexicon.read_text() and "F AY V" in lexicon.read_text()
    assert run(["edit", "word", str(recorded.folder), "1", "--phonemes", "F AA DH ZZ"]) != 0
    assert "ZZ" in capsys.readouterr().err
    before = recorded.edits.read_bytes()
    folder_as_lexicon = tmp_path / "a-folder.dict"
    folder_as_lexicon.mkdir()
    assert run(["edit", "word", str(recorded.folder), "1", "--phonemes", "F AA DH ER", "--lexicon", str(folder_as_lexicon)]) == 73
    assert run(["edit", "word", str(recorded.folder), "1", "--phonemes", "F AA DH ER",
                "--lexicon", str(tmp_path / "absent" / "names.dict")]) == 73
    assert recorded.edits.read_bytes() == before  # a lexicon that cannot take the entry: the edit is not made either


def test_tts_word_is_spoken_again_into_a_new_audio_file(spoken):
    original = spoken.dialogue.read_bytes()
    editor = ShotEditor(spoken.shot)
    start, end = editor.word_stretch(WRONG)
    retype_word(editor, WRONG, text="five")
    editor.save()  # /Shot/Audio now plays the edited audio
    edited = spoken.folder / _played(spoken)
    assert spoken.dialogue.read_bytes() == original and edited.name.startswith("edits-") and edited.is_file()
    new, rate = soundfile.read(edited, dtype="int16")
    old, _ = soundfile.read(spoken.dialogue, dtype="int16")
    first, last = round(start * rate), round(end * rate)
    assert new.shape == old.shape
    assert np.array_equal(new[:first], old[:first]) and np.array_equal(new[last:], old[last:])
    assert not np.array_equal(new[first:last], old[first:last]) and np.abs(new[first:last]).max() > 1000
    word = [c.marker for c in _composed(spoken).markers if c.active and c.marker.word == "five"]
    assert [p for m in word for p in m.phonemes] == ["F", "AY", "V"]


def test_a_tts_word_is_spoken_as_its_pronunciation(spoken):
    editor = ShotEditor(spoken.shot)
    retype_word(editor, WRONG, text="Fyve", phonemes="F AY1 V")
    editor.save()
    word = [c.marker for c in _composed(spoken).markers if c.active and c.marker.word_index == WRONG]
    assert [p for m in word for p in m.phonemes] == ["F", "AY", "V"]


def test_speaking_the_line_again_keeps_the_word_edit(spoken):
    assert run(["edit", "word", str(spoken.folder), str(WRONG), "--text", "five"]) == 0
    played = _played(spoken)
    assert played.startswith("./edits-")
    speak(TYPED, spoken.folder, options=OPTIONS)
    composed = _composed(spoken)
    assert composed.info.transcript == "Bob's father moved five boxes." and not composed.orphans
    assert "five" in {c.marker.word for c in composed.markers if c.active}
    assert _played(spoken) == played


def test_a_recording_over_a_spoken_word_edit_is_warned_about_and_a_broken_edit_audio_refused(spoken, caplog):
    assert run(["edit", "word", str(spoken.folder), str(WRONG), "--text", "five"]) == 0
    duration = soundfile.info(spoken.dialogue).duration
    with caplog.at_level(logging.WARNING, logger="usdface.pipeline"):
        assert edited_audio(spoken, duration, spoken=True) == spoken.folder / _played(spoken)
        assert not caplog.records  # the same spoken line again: the edit's audio still fits it
        edited_audio(spoken, duration, spoken=False)  # a recording synced into the folder
    assert any("instead of the recording" in record.getMessage() for record in caplog.records)
    (spoken.folder / _played(spoken)).write_bytes(b"not a wav")
    with pytest.raises(AudioError, match="cannot be read"):
        speak(TYPED, spoken.folder, options=OPTIONS)


def test_flite_speech_is_refused_with_the_reason(made, tmp_path):
    paths = _copy(made, "flite", tmp_path)
    before = paths.edits.read_bytes()
    with pytest.raises(EditError, match="flite.*speak the line again"):
        retype_word(ShotEditor(paths.shot), WRONG, text="five")
    assert paths.edits.read_bytes() == before


def test_moving_a_word_with_its_phonemes(recorded, capsys):
    before = _composed(recorded)
    word = [c.marker for c in before.markers if c.active and c.marker.word_index == 1]
    refused = run(["edit", "word", str(recorded.folder), "1", "--shift", "0.03"])
    assert refused != 0 and "--trim" in capsys.readouterr().err
    assert run(["edit", "word", str(recorded.folder), "1", "--shift", "0.03", "--trim"]) == 0
    moved = {c.marker.name: c.marker for c in _composed(recorded).markers if c.active}
    assert all(abs(moved[m.name].start - (m.start + 0.03)) < 1e-9 for m in word)
    assert run(["edit", "word", str(recorded.folder), "1", "--start", f"{word[0].start:.6f}", "--trim"]) == 0
    back = {c.marker.name: c.marker for c in _composed(recorded).markers if c.active}
    assert all(abs(back[m.name].start - m.start) < 1e-6 for m in word)


def test_shifting_a_range(recorded):
    before = {c.marker.name: c.marker for c in _composed(recorded).markers if c.active}
    assert run(["edit", "range", str(recorded.folder), "--from", "0.5", "--to", "1.0", "--shift", "-0.01", "--trim"]) == 0
    after = {c.marker.name: c.marker for c in _composed(recorded).markers if c.active}
    inside = [n for n, m in before.items() if 0.5 <= m.start < 1.0 and m.reduction != "dropped"]
    assert inside and all(abs(after[n].start - (before[n].start - 0.01)) < 1e-9 for n in inside)
    assert all(after[n].start == m.start for n, m in before.items() if m.start >= 1.0)


def test_options_derive_again_keeping_edits_and_reporting_orphans(recorded, capsys):
    keys = _composed(recorded).expressions
    editor = ShotEditor(recorded.shot)
    editor.set_intensity("w000_p01", 0.6)
    editor.set_intensity("w004_p05", 0.4)  # the last Z of "boxes": level 4 merges it into w004_p04
    retype_word(editor, WRONG, text="five")
    editor.save()
    assert run(["edit", "options", str(recorded.folder), "--reduction", "4", "--interp", "cohen_massaro"]) == 0
    captured = capsys.readouterr()
    assert "madsen4, reduction 4, cohen_massaro" in captured.out
    assert [line for line in captured.err.splitlines() if "orphaned edit" in line] == [
        f"orphaned edit: {TRACK_PRIM}/w004_p05 in {recorded.edits} (it no longer applies; kept)"]
    after = _composed(recorded)
    assert (after.info.viseme_set, after.info.reduction, after.info.interpolation) == ("madsen4", 4, "cohen_massaro")
    assert keys and after.expressions == keys
    intensities = {c.marker.name: c.marker.intensity for c in after.markers}
    assert intensities["w000_p01"] == pytest.approx(0.6) and "w004_p05" not in intensities
    assert "w004_p05" in recorded.edits.read_text(), "an orphaned edit is kept"
    word = [c.marker for c in after.markers if c.active and c.marker.word == "five"]
    assert word and {m.viseme for m in word} <= set(viseme_set("madsen4").visemes)
    assert after.info.transcript == "bob's father moved five boxes"
    back = rederive(recorded.shot, reduction=1, interpolation="linear")
    assert not back.orphans and back.info.viseme_set == "fd16"
    intensities = {c.marker.name: c.marker.intensity for c in _composed(recorded).markers}
    assert intensities["w004_p05"] == pytest.approx(0.4) and intensities["w000_p01"] == pytest.approx(0.6)
    assert [p for m in _composed(recorded).markers if m.active and m.marker.word == "five" for p in m.marker.phonemes] == ["F", "AY", "V"]


def test_options_put_back_the_track_when_the_edits_do_not_bake(recorded):
    editor = ShotEditor(recorded.shot)
    vowel = next(c.marker for c in editor.track().markers if c.marker.name == "w004_p04")  # IH of "boxes"
    editor.retime(vowel.name, start=vowel.start + 0.01, trim=True)  # at level 4 it holds IH Z and runs past the line
    editor.save()
    kept = {path: path.read_bytes() for path in (recorded.track, recorded.edits, recorded.anim)}
    with pytest.raises(EditError, match="past the end of the line"):
        rederive(recorded.shot, reduction=4)
    assert {path: path.read_bytes() for path in kept} == kept
    with pytest.raises(EditError, match="changed since"):
        rederive(recorded.shot, reduction=2, expected_version="0" * 64)


def test_options_on_a_shot_made_before_phones_were_stored(recorded):
    generated = _composed(recorded)
    write_track_layer(recorded.track, generated.info, [c.marker for c in generated.markers], generated.expressions)
    assert not read_phones(open_shot(recorded.shot))
    result = rederive(recorded.shot, reduction=2)
    assert result.warnings and "rebuilt from its markers" in result.warnings[0]
    composed = _composed(recorded)
    assert composed.info.viseme_set == "fd10" and not composed.orphans
    assert [p for c in composed.markers if c.marker.word_index == 1 for p in c.marker.phonemes] == ["F", "AA", "DH", "ER"]


def test_text_the_audio_does_not_say_is_refused(recorded):
    before = recorded.edits.read_bytes()
    editor = ShotEditor(recorded.shot)
    with pytest.raises(EditError, match="could not be aligned.*check the text"):
        retype_word(editor, WRONG, text="thunderstorm")
    editor.discard()
    assert recorded.edits.read_bytes() == before


def test_a_word_of_another_language_is_spoken_again_in_its_voice(tmp_path):
    paths = ShotPaths(tmp_path / "fr")
    speak("Le chat mange une pomme rouge.", paths.folder, options=ShotOptions(language="fr", reduction=1))
    assert run(["edit", "word", str(paths.folder), "5", "--text", "verte"]) == 0
    composed = _composed(paths)
    assert composed.info.transcript.endswith("pomme verte.") and _played(paths).startswith("./edits-")
    assert [p for c in composed.markers if c.active and c.marker.word == "verte" for p in c.marker.phonemes] == ["v", "ɛ", "ʁ", "t"]


def test_a_viseme_chosen_by_hand_becomes_the_new_sets_nearest(recorded):
    editor = ShotEditor(recorded.shot)
    editor.replace_viseme("w000_p00", "AA")  # the first B of "Bob's", shown open
    editor.save()
    result = rederive(recorded.shot, visemes="madsen4")
    assert any("w000_p00 AA -> " in warning for warning in result.warnings)
    shown = {c.marker.name: c.marker.viseme for c in _composed(recorded).markers}
    assert shown["w000_p00"] == convert("AA", "fd16", "madsen4") != "AA"


def test_a_stretch_too_short_to_speak_into_is_refused(spoken):
    from usdface import rework

    editor = ShotEditor(spoken.shot)
    before = list(spoken.folder.iterdir())
    with pytest.raises(EditError, match="too short"):
        rework._spoken_again(editor, editor.track().info, "five", 0.5, 0.505, None)
    with pytest.raises(EditError, match="too short"):  # a stretch past the end of the audio
        rework._spoken_again(editor, editor.track().info, "five", editor.duration + 1.0, editor.duration + 2.0, None)
    assert list(spoken.folder.iterdir()) == before
