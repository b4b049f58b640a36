"""Text-to-speech engines: real audio on disk with the engines' own phoneme timing."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import soundfile

from usdface import phonemes
from usdface.errors import OptionError, SpeechEngineError, TextError, UsdFaceError
from usdface.speech import engines, get_engine, synthesis, synthesize
from usdface.speech.espeak import EspeakEngine
from usdface.speech.flite import parse_psdur
from usdface.speech.synthesis import Speech, SpeechEngine, register
from usdface.speech.text import words
from usdface.track import SILENCE, PhonemeSegment

SENTENCE = "Hello world, the fire is here. I paid $5 for 2 books."


def _assert_exact_cover(track) -> None:
    """Segments tile 0..duration without gaps, and the duration is the WAV's length."""
    info = soundfile.info(track.audio)
    assert track.duration == info.frames / info.samplerate
    assert track.segments[0].start == 0.0
    assert track.segments[-1].end == track.duration
    for before, after in zip(track.segments, track.segments[1:]):
        assert before.end == after.start
        assert not (before.is_silence and after.is_silence)
    assert sum(s.duration for s in track) == pytest.approx(track.duration, abs=1e-9)
    assert all(s.duration > 0 for s in track)
    assert all(phonemes.is_phoneme(s.phoneme) for s in track)


@pytest.fixture(scope="module")
def espeak_track(tmp_path_factory):
    return synthesize(SENTENCE, tmp_path_factory.mktemp("espeak") / "line.wav")


@pytest.fixture(scope="module")
def flite_track(tmp_path_factory):
    return synthesize(SENTENCE, tmp_path_factory.mktemp("flite") / "line.wav", engine="flite")


def test_registry_lists_engines_with_voices():
    assert {"espeak-ng", "flite"} <= set(engines())
    assert "en-us" in get_engine("espeak-ng").voices()
    assert {"slt", "awb", "rms", "kal"} <= set(get_engine("flite").voices())
    with pytest.raises(SpeechEngineError):
        get_engine("sapi")


class _ToneEngine(SpeechEngine):
    """One second of a 220 Hz tone at 8 kHz, said as "AA" from 0.25 s to 0.75 s."""

    name = "tone"
    default_voice = "sine"

    def voices(self) -> tuple[str, ...]:
        return ("sine",)

    def speak(self, text: str, voice: str, *, rate: float | None, pitch: float | None, volume: float | None) -> Speech:
        pcm = (8000 * np.sin(2 * np.pi * 220 * np.arange(8000) / 8000)).astype(np.int16)
        return Speech(pcm, 8000, [PhonemeSegment("AA", 0.25, 0.75, text, 0, 1)], f"tone voice {voice}", text)


def test_a_registered_engine_is_looked_up_and_its_speech_written_and_covered(monkeypatch, tmp_path):
    monkeypatch.setattr(synthesis, "_registry", dict(engines()))
    register(_ToneEngine())
    assert {"espeak-ng", "flite", "tone"} <= set(engines())
    track = synthesize("ah", tmp_path / "tone.wav", engine="tone")
    _assert_exact_cover(track)
    assert [(s.phoneme, s.start, s.end) for s in track] == [("SIL", 0.0, 0.25), ("AA", 0.25, 0.75), ("SIL", 0.75, 1.0)]
    assert (track.source, track.engine, track.transcript, track.audio) == ("tts", "tone voice sine", "ah", tmp_path / "tone.wav")


@pytest.mark.parametrize("fixture", ["espeak_track", "flite_track"])
def test_tracks_cover_the_audio_exactly_with_words_in_order(request, fixture):
    track = request.getfixturevalue(fixture)
    _assert_exact_cover(track)
    assert track.source == "tts"
    assert track.words() == ["hello", "world", "the", "fire", "is", "here", "i", "paid", "five", "dollars", "for", "two", "books"]
    assert track.transcript.startswith("Hello world, the fire is here.")
    speech = track.speech()
    assert [s.phoneme for s in speech[:4]] == ["HH", "AH", "L", "OW"]
    assert [s.stress for s in speech[:4]] == [-1, 0, -1, 1]
    assert all(s.stress in (0, 1, 2) for s in speech if phonemes.is_vowel(s.phoneme))
    assert all(s.stress == -1 for s in speech if not phonemes.is_vowel(s.phoneme))
    assert any(s.is_silence and s.duration > 0.05 for s in track.segments[1:-1])  # the pause at the comma or full stop


FOLDED_LINES = ("a map of the moon", "out of the blue", "one of the best of them", "the end of the day at the top of the hill",
                "I want to go to the store.", "It's a lot of it, isn't it?", 'Hi <mark name="m1"/> out of the blue')


@pytest.mark.parametrize("engine", ["espeak-ng", "flite"])
@pytest.mark.parametrize("line", FOLDED_LINES)
def test_every_word_of_the_text_is_its_own_word_on_the_track(engine, line, tmp_path):
    """espeak-ng speaks "of the" as one word; on the track they stay two, each with its own phonemes."""
    track = synthesize(line, tmp_path / "line.wav", engine=engine)
    assert track.words() == words(line)
    spoken = {s.word_index for s in track.segments if s.word_index >= 0}
    assert spoken == set(range(len(words(line))))


def test_espeak_shares_a_folded_word_by_each_words_pronunciation(tmp_path):
    track = synthesize("a map of the moon", tmp_path / "line.wav")
    by_word = [[s.phoneme for s in track.speech() if s.word_index == index] for index in range(5)]
    assert by_word[2:4] == [["AH", "V"], ["DH", "AH"]]


def test_espeak_reports_engine_voice_and_splits_two_phone_mnemonics(espeak_track):
    assert espeak_track.engine.startswith("espeak-ng ") and espeak_track.engine.endswith("voice en-us")
    fire = [s.phoneme for s in espeak_track if s.word == "fire"]
    assert fire == ["F", "AY", "ER"]  # espeak's aI3


def test_espeak_is_deterministic_and_safe_from_threads(tmp_path, espeak_track):
    results: dict[int, object] = {}
    errors: list[BaseException] = []

    def speak(index: int) -> None:
        try:
            results[index] = synthesize(SENTENCE, tmp_path / f"t{index}.wav")
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=speak, args=(i,)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors
    reference = [(s.phoneme, s.start, s.end, s.word, s.stress) for s in espeak_track]
    for index in range(4):
        assert [(s.phoneme, s.start, s.end, s.word, s.stress) for s in results[index]] == reference
        assert (tmp_path / f"t{index}.wav").read_bytes() == espeak_track.audio.read_bytes()


def test_espeak_rate_voice_and_marks(tmp_path):
    slow = synthesize("Good morning to you all", tmp_path / "slow.wav", rate=120)
    fast = synthesize("Good morning to you all", tmp_path / "fast.wav", rate=300)
    assert fast.duration < 0.7 * slow.duration
    british = synthesize("Good morning to you all", tmp_path / "gb.wav", voice="en-gb")
    assert "voice en-gb" in british.engine
    result = EspeakEngine().synthesize('One <mark name="middle"/> two <mark name="end"/> three', tmp_path / "m.wav")
    assert [m.name for m in result.marks] == ["middle", "end"]
    two = next(s for s in result.track if s.word == "two")
    three = next(s for s in result.track if s.word == "three")
    assert result.marks[0].time <= two.start + 1e-6 and result.marks[1].time <= three.start + 1e-6
    assert result.marks[0].time < result.marks[1].time
    assert result.track.words() == ["one", "two", "three"]
    with pytest.raises(OptionError, match="espeak-ng has no language .no-such-voice."):
        synthesize("hello", tmp_path / "x.wav", voice="no-such-voice")
    with pytest.raises(OptionError, match="rate"):
        synthesize("hello", tmp_path / "x.wav", rate=5)


def test_temporary_output_still_gives_real_timing():
    track = synthesize("Quick test")
    try:
        _assert_exact_cover(track)
        assert track.audio.name.startswith("usdface-espeak-")
    finally:
        track.audio.unlink()


def test_flite_voices_and_kal_overshoot_is_clamped(tmp_path):
    for voice in ("kal", "awb"):
        track = synthesize("The birch canoe slid on the smooth planks.", tmp_path / f"{voice}.wav", engine="flite", voice=voice)
        _assert_exact_cover(track)
        assert track.words() == ["the", "birch", "canoe", "slid", "on", "the", "smooth", "planks"]
        assert f"voice {voice}" in track.engine
    louder = synthesize("Smooth planks", tmp_path / "loud.wav", engine="flite", volume=150)
    quieter = synthesize("Smooth planks", tmp_path / "quiet.wav", engine="flite", volume=50)
    assert abs(soundfile.read(louder.audio)[0]).max() > 2 * abs(soundfile.read(quieter.audio)[0]).max()
    with pytest.raises(OptionError, match="no voice"):
        synthesize("hello", tmp_path / "x.wav", engine="flite", voice="nobody")


def test_parse_psdur_ignores_noise():
    assert parse_psdur("pau:0.1 junk hh:0.2 x:y\n") == [("pau", 0.1), ("hh", 0.2)]


@pytest.mark.parametrize("engine", ["espeak-ng", "flite"])
@pytest.mark.parametrize("text", ["", "   ", "?!.", "日本語"])
def test_unpronounceable_text_raises_and_writes_nothing(tmp_path, engine, text):
    out = tmp_path / "never.wav"
    with pytest.raises(TextError) as caught:
        synthesize(text, out, engine=engine)
    assert isinstance(caught.value, UsdFaceError)
    assert not out.exists()


def test_silence_segments_have_no_words(espeak_track):
    for segment in espeak_track:
        if segment.phoneme == SILENCE:
            assert segment.word == "" and segment.word_index == -1


def _synthesise_in_forked_child(queue) -> None:  # type: ignore[no-untyped-def]
    import os

    from usdface.speech import espeak

    server = espeak._servers[False]
    inherited = server.process
    pcm = espeak.raw_synthesis(SENTENCE, "en-us").pcm.tobytes()
    queue.put((pcm, server.owner == os.getpid() and server.process is not inherited))


def test_espeak_fork_server_gives_what_a_fresh_worker_gives():
    import json
    import multiprocessing
    import subprocess
    import sys

    from usdface.speech import espeak_native
    from usdface.speech.espeak import raw_synthesis

    request = {"text": SENTENCE, "voice": "en-us", "ssml": False, "parameters": {}}
    fresh = subprocess.run([sys.executable, "-I", espeak_native.__file__], input=json.dumps(request).encode(),
                           capture_output=True, check=True).stdout.partition(b"\n")[2]
    served = [raw_synthesis(SENTENCE, "en-us").pcm.tobytes() for _ in range(3)]
    assert served == [fresh] * 3
    # a process forked from this one starts its own server rather than sharing this one's pipes
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_synthesise_in_forked_child, args=(queue,))
    child.start()
    assert queue.get(timeout=60) == (fresh, True)
    child.join(timeout=60)
    assert child.exitcode == 0
    assert raw_synthesis(SENTENCE, "en-us").pcm.tobytes() == fresh
