"""Forced alignment and phone recognition on real audio written to disk."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import pytest
import soundfile

from usdface.errors import AudioError, SpeechEngineError, TextError
from usdface.speech import align, phonemes_for_audio, recognize, synthesize
from usdface.speech.audio import load_audio
from usdface.speech.chunking import speech_chunks
from usdface.speech.recognize import NO_SPEECH_WARNING
from usdface.track import SILENCE, PhonemeTrack

SENTENCE = "The birch canoe slid on the smooth planks of the quiet harbour."
OOV_SENTENCE = "The zorblatt gave seven quibberfloops to Mister Vantravistan."
TESTDATA = Path("/usr/share/pocketsphinx/test/data")


def _word_starts(track: PhonemeTrack) -> list[float]:
    starts: dict[int, float] = {}
    for segment in track.speech():
        starts.setdefault(segment.word_index, segment.start)
    return [starts[i] for i in sorted(starts)]


def _assert_covers(track: PhonemeTrack) -> None:
    assert track.segments[0].start == 0.0
    assert track.segments[-1].end == pytest.approx(track.duration, abs=1e-9)
    for before, after in zip(track.segments, track.segments[1:]):
        assert before.end == pytest.approx(after.start, abs=1e-9)


@pytest.fixture(scope="module")
def spoken(tmp_path_factory):
    """A flite sentence on disk: (ground-truth TTS track, its alignment)."""
    wav = tmp_path_factory.mktemp("align") / "birch.wav"
    truth = synthesize(SENTENCE, wav, engine="flite")
    return truth, align(wav, SENTENCE)


def test_alignment_recovers_the_words_in_order_near_the_truth(spoken):
    truth, aligned = spoken
    assert aligned.source == "alignment" and not aligned.warnings
    assert aligned.engine.startswith("pocketsphinx ")
    assert aligned.words() == truth.words()
    assert aligned.duration == pytest.approx(truth.duration, abs=1e-3)
    _assert_covers(aligned)
    errors = np.abs(np.array(_word_starts(aligned)) - np.array(_word_starts(truth)))
    assert np.median(errors) < 0.03 and errors.max() < 0.1
    assert all(0.0 <= s.confidence <= 1.0 for s in aligned)
    assert np.median([s.confidence for s in aligned.speech()]) > 0.5
    canoe = [s for s in aligned if s.word == "canoe"]
    assert [s.phoneme for s in canoe] == ["K", "AH", "N", "UW"] and [s.stress for s in canoe] == [-1, 0, -1, 1]


def test_out_of_dictionary_words_align(tmp_path):
    wav = tmp_path / "oov.wav"
    truth = synthesize(OOV_SENTENCE, wav, engine="flite")
    aligned = align(wav, OOV_SENTENCE)
    assert aligned.source == "alignment" and not aligned.warnings
    assert aligned.words() == ["the", "zorblatt", "gave", "seven", "quibberfloops", "to", "mister", "vantravistan"]
    for word in ("zorblatt", "quibberfloops", "vantravistan"):
        segments = [s for s in aligned if s.word == word]
        assert len(segments) >= 5
        assert sum(s.duration for s in segments) > 0.25
    errors = np.abs(np.array(_word_starts(aligned)) - np.array(_word_starts(truth)))
    assert np.median(errors) < 0.04


def test_a_wrong_transcript_falls_back_to_recognition_with_a_warning(spoken):
    truth, _ = spoken
    for wrong in ("Now is the winter of our discontent made glorious summer by this sun of York.", "hello",
                  "A black cat sat on a red mat by the door today."):
        track = align(truth.audio, wrong)
        assert track.source == "recognition"
        assert len(track.warnings) == 1 and "recognised without the transcript" in track.warnings[0]
        assert track.words() == []
        assert len(track.speech()) > 10
        _assert_covers(track)


def test_recognition_without_a_transcript(spoken):
    truth, _ = spoken
    track = phonemes_for_audio(truth.audio)
    assert track.source == "recognition" and track.words() == [] and not track.warnings
    _assert_covers(track)
    said = [s.phoneme for s in truth.speech()]
    heard = [s.phoneme for s in track.speech()]
    assert 0.6 * len(said) < len(heard) < 1.5 * len(said)
    assert _edit_distance(said, heard) / len(said) < 0.6  # allphone mode: a rough but related phone string


def _edit_distance(a: list[str], b: list[str]) -> int:
    row = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        previous, row[0] = row[0], i
        for j, y in enumerate(b, 1):
            previous, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, previous + (x != y))
    return row[-1]


def test_silence_only_audio_gives_an_all_silence_track(tmp_path):
    path = tmp_path / "room_tone.flac"
    soundfile.write(path, np.zeros(3 * 44100, dtype=np.float32), 44100, format="FLAC")
    for track in (recognize(path), align(path, "hello there")):
        assert [s.phoneme for s in track] == [SILENCE]
        assert track.duration == pytest.approx(3.0) and track.warnings == (NO_SPEECH_WARNING,)


def test_bad_inputs_raise_typed_errors(tmp_path, spoken):
    truth, _ = spoken
    with pytest.raises(AudioError):
        align(tmp_path / "missing.wav", "hello")
    broken = tmp_path / "broken.wav"
    broken.write_bytes(b"RIFF\x00\x00garbage" * 10)
    with pytest.raises(AudioError):
        recognize(broken)
    for empty in ("", "  ...  "):
        with pytest.raises(TextError):
            align(truth.audio, empty)


@pytest.mark.slow
def test_long_audio_is_aligned_in_pieces(tmp_path):
    sentences = [
        "Glue the sheet to the dark blue background.",
        "It is easy to tell the depth of a well.",
        "These days a chicken leg is a rare dish.",
        "Rice is often served in round bowls.",
        "The juice of lemons makes fine punch.",
        "The box was thrown beside the parked truck.",
        "Four hours of steady work faced us.",
        "A large size in stockings is hard to sell.",
    ]
    pieces, truths = [], []
    rate = None
    for index, sentence in enumerate(sentences):
        track = synthesize(sentence, tmp_path / f"s{index}.wav", engine="flite")
        samples, rate = soundfile.read(track.audio, dtype="float32")
        pieces.append(samples)
        truths.append(track)
    pause = np.zeros(int(0.7 * rate), dtype=np.float32)
    order = [i % len(sentences) for i in range(24)]
    audio_parts, transcript, expected_starts, clock = [], [], [], 0.0
    for index in order:
        audio_parts += [pieces[index], pause]
        transcript.append(sentences[index])
        expected_starts += [clock + t for t in _word_starts(truths[index])]
        clock += (pieces[index].size + pause.size) / rate
    long_path = tmp_path / "long.wav"
    soundfile.write(long_path, np.concatenate(audio_parts), rate)
    assert 60 < clock < 120
    assert len(speech_chunks(load_audio(long_path))) >= 3

    aligned = align(long_path, " ".join(transcript))

    assert aligned.source == "alignment" and not aligned.warnings
    assert aligned.words() == [w for s in order for w in truths[s].words()]
    errors = np.abs(np.array(_word_starts(aligned)) - np.array(expected_starts))
    assert np.median(errors) < 0.03 and np.percentile(errors, 95) < 0.1
    _assert_covers(aligned)


def _testdata_transcripts(folder: str, transcription: str) -> list[tuple[Path, str]]:
    base = TESTDATA / folder
    if not (base / transcription).is_file():
        pytest.skip(f"pocketsphinx-testdata is not installed ({base} missing); apt install pocketsphinx-testdata")
    items = []
    for line in (base / transcription).read_text().splitlines():
        words = line.replace("<s>", "").replace("</s>", "").strip()
        text, _, name = words.rpartition("(")
        items.append((base / f"{name.strip(') ')}.wav", text.strip()))
    return items


@pytest.mark.parametrize(("folder", "transcription", "picks"), [("librivox", "transcription", (1, 4)), ("cards", "cards.transcription", (0, 4))])
def test_recorded_human_speech_aligns(folder, transcription, picks):
    items = _testdata_transcripts(folder, transcription)
    for index in picks:
        path, text = items[index]
        track = align(path, text)
        assert track.source == "alignment" and not track.warnings, track.warnings
        assert track.words() == text.split()
        assert track.duration == pytest.approx(soundfile.info(path).duration, abs=1e-3)
        _assert_covers(track)
        spans: dict[int, list[float]] = {}
        for segment in track.speech():
            spans.setdefault(segment.word_index, []).append(segment.duration)
            assert segment.duration >= 0.005
        for durations in spans.values():
            assert 0.03 <= sum(durations) <= 1.5


@pytest.fixture(scope="module")
def two_piece_audio(tmp_path_factory):
    """About 40 s of flite speech with pauses (two pieces to decode), and its transcript."""
    folder = tmp_path_factory.mktemp("pieces")
    sentences = ["Glue the sheet to the dark blue background.", "The juice of lemons makes fine punch.",
                 "Four hours of steady work faced us.", "Rice is often served in round bowls."]
    parts, said, rate = [], [], 16000
    for index in range(16):
        track = synthesize(sentences[index % 4], folder / f"s{index}.wav", engine="flite")
        samples, rate = soundfile.read(track.audio, dtype="float32")
        parts += [samples, np.zeros(int(0.6 * rate), dtype=np.float32)]
        said.append(sentences[index % 4])
    path = folder / "two_pieces.wav"
    soundfile.write(path, np.concatenate(parts), rate)
    return load_audio(path), " ".join(said)


@pytest.mark.slow
def test_parallel_decoding_gives_the_serial_result(two_piece_audio):
    from usdface.speech.align import SAMPLE_S, align_audio

    audio, transcript = two_piece_audio
    assert len(speech_chunks(audio)) >= 2 and audio.duration > SAMPLE_S
    serial = align_audio(audio, transcript, workers=1)
    parallel = align_audio(audio, transcript, workers=2)
    assert serial.source == "alignment" and not serial.warnings
    assert parallel.segments == serial.segments
    assert serial.words() == text_words(transcript)


@pytest.mark.slow
def test_a_wrong_transcript_of_long_audio_falls_back(two_piece_audio):
    from usdface.speech.align import align_audio

    audio, _ = two_piece_audio
    wrong = " ".join(["Now is the winter of our discontent made glorious summer by this sun of York."] * 6)
    track = align_audio(audio, wrong, workers=2)
    assert track.source == "recognition" and len(track.warnings) == 1
    assert "recognised without the transcript" in track.warnings[0]
    _assert_covers(track)


def text_words(transcript: str) -> list[str]:
    from usdface.speech.text import words

    return words(transcript)


ESPEAK_LINES = (
    "The quick brown fox jumps over the lazy dog.", "She sells sea shells by the sea shore every summer morning.",
    "Please bring the big blue box of paper to my office.", "We were thinking about visiting our friends in the north.",
    "How much wood would a woodchuck chuck if it could chuck wood?",
    "Television pictures arrived from the moon in nineteen sixty nine.",
    "A judge gave the young jury a very short choice.", "Thank you for waiting, the doctor will see you shortly.",
    "My father always said that patience is a virtue.", "Fresh vegetables and warm bread were waiting on the table.",
    "Which way is the train station from here, please?", "Seven gray geese flew over the frozen lake at dawn.",
)


@pytest.fixture(scope="module")
def long_espeak_audio(tmp_path_factory):
    """About 40 s of espeak-ng lines at several rates joined by short silences, and its transcript."""
    folder = tmp_path_factory.mktemp("espeak_long")
    parts, rate = [], 22050
    for index, line in enumerate(ESPEAK_LINES):
        track = synthesize(line, folder / f"l{index}.wav", rate=(165, 180, 150, 195)[index % 4])
        samples, rate = soundfile.read(track.audio, dtype="float32")
        parts += [samples, np.zeros(int(0.35 * rate), dtype=np.float32)]
    parts.append(np.zeros(int(40.0 * rate) - sum(p.size for p in parts), dtype=np.float32))
    path = folder / "espeak_long.wav"
    soundfile.write(path, np.concatenate(parts), rate)
    return load_audio(path), " ".join(ESPEAK_LINES)


def test_long_espeak_speech_aligns_with_its_transcript(long_espeak_audio):
    from usdface.speech.align import SAMPLE_S, align_audio

    audio, transcript = long_espeak_audio
    assert audio.duration > SAMPLE_S and len(speech_chunks(audio)) >= 2
    track = align_audio(audio, transcript, workers=2)
    assert track.source == "alignment" and not track.warnings, track.warnings
    assert track.words() == text_words(transcript)


@pytest.mark.slow
def test_long_espeak_speech_with_a_wrong_transcript_falls_back(long_espeak_audio):
    from usdface.speech.align import align_audio

    audio, transcript = long_espeak_audio
    wrong = " ".join(["Glue the sheet to the dark blue background.", "The juice of lemons makes fine punch.",
                      "Four hours of steady work faced us.", "Rice is often served in round bowls."] * 4)
    assert abs(len(wrong) - len(transcript)) < 0.25 * len(transcript)
    track = align_audio(audio, wrong, workers=2)
    assert track.source == "recognition" and len(track.warnings) == 1
    assert "recognised without the transcript" in track.warnings[0]
    _assert_covers(track)


def test_decoding_does_not_depend_on_what_was_decoded_before(spoken):
    from usdface.speech import sphinx
    from usdface.speech.align import align_phones
    from usdface.speech.text import words

    truth, _ = spoken
    audio = load_audio(truth.audio)
    pcm = audio.pcm16()
    said = words(SENTENCE)
    aligned, recognised = align_phones(audio, said), sphinx.recognize_phones(pcm)
    # other audio through recognition and alignment in between
    other = pcm[len(pcm) // 3:]
    sphinx.recognize_phones(other[::-1])
    with contextlib.suppress(SpeechEngineError):
        align_phones(load_audio(truth.audio), said[3:])
    assert sphinx.recognize_phones(pcm) == recognised
    assert align_phones(audio, said) == aligned


def test_pronunciations_come_from_the_pronouncing_dictionary_else_g2p():
    from usdface.speech import sphinx

    assert sphinx._dictionary_lines("the") == [b"the DH AH", b"the(2) DH IY"]
    assert sphinx._dictionary_lines("'bout") == [b"'bout B AW T"]  # the first entry
    assert sphinx._dictionary_lines("zyuganov")[0].startswith(b"zyuganov ")
    assert sphinx._dictionary_lines("quibberfloops") == []
    assert sphinx.pronunciations("read") == (("R", "EH", "D"), ("R", "IY", "D"))
    assert len(sphinx.pronunciations("quibberfloops")) == 1 and len(sphinx.pronunciations("quibberfloops")[0]) >= 6


def test_the_prefix_search_takes_the_words_the_audio_holds(spoken):
    from usdface.speech import sphinx, viterbi
    from usdface.speech.acoustic_model import load_model
    from usdface.speech.features import cepstra, model_features
    from usdface.speech.text import words

    truth, _ = spoken
    samples = np.frombuffer(load_audio(truth.audio).pcm16(), dtype=np.int16)
    said = words(SENTENCE)
    offered = said + words("and the boy was there when the sun rose")
    model = load_model()

    def taken(part: np.ndarray, offered: list[str]) -> int:
        graph = viterbi.transcript_graph([sphinx.pronunciations(w) for w in offered], offered, prefix=True, model=model)
        features = model_features(cepstra(part))
        path, _ = viterbi.search(graph, viterbi.state_scores(graph, features, model))
        return viterbi.words_said(graph, path)

    assert taken(samples, offered) == len(said)
    assert 0 < taken(samples[: samples.size // 2], said) < len(said)


def _align_in_daemon(path: str, transcript: str, results) -> None:  # type: ignore[no-untyped-def]
    try:
        results.put(align(path, transcript).source)
    except Exception as exc:  # noqa: BLE001 - reported to the test
        results.put(repr(exc))


def test_alignment_runs_in_a_daemonic_process(spoken):
    """A pool's or a cluster's worker may not start processes: it decodes serially."""
    import multiprocessing

    truth, _ = spoken
    context = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
    results = context.Queue()
    process = context.Process(target=_align_in_daemon, args=(str(truth.audio), SENTENCE, results), daemon=True)
    process.start()
    try:
        assert results.get(timeout=120) == "alignment"
    finally:
        process.join(timeout=30)
