"""Reading every common audio file a person has into 16 kHz mono float."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile
import soxr

from usdface.errors import AudioError, InputFileError
from usdface.speech import audio as audio_module
from usdface.speech import synthesize
from usdface.speech.audio import load_audio, loudness_envelope
from usdface.speech.chunking import has_speech, speech_chunks


@pytest.fixture(scope="module")
def speech(tmp_path_factory) -> tuple[np.ndarray, int]:
    """Real synthesised speech (float samples, rate), made once."""
    wav = tmp_path_factory.mktemp("speech") / "hello.wav"
    synthesize("Hello there, this is a short test of the audio reader.", wav)
    samples, rate = soundfile.read(wav, dtype="float32")
    return samples, rate


def _similarity(loaded: np.ndarray, reference: np.ndarray, max_lag: int = 2400) -> float:
    """Peak normalised cross-correlation of two 16 kHz signals within +-150 ms."""
    n = min(loaded.size, reference.size)
    a, b = loaded[:n].astype(np.float64), reference[:n].astype(np.float64)
    size = 1 << int(np.ceil(np.log2(2 * n)))
    correlation = np.fft.irfft(np.fft.rfft(a, size) * np.conj(np.fft.rfft(b, size)), size)
    window = np.concatenate([correlation[: max_lag + 1], correlation[-max_lag:]])
    return float(window.max() / (np.linalg.norm(a) * np.linalg.norm(b)))


CASES = [
    ("pcm8.wav", "WAV", "PCM_U8", 16000, 1, 0.95),
    ("pcm16.wav", "WAV", "PCM_16", 22050, 1, 0.99),
    ("pcm24.wav", "WAV", "PCM_24", 22050, 1, 0.99),
    ("pcm32.wav", "WAV", "PCM_32", 22050, 1, 0.99),
    ("float.wav", "WAV", "FLOAT", 22050, 1, 0.99),
    ("double.wav", "WAV", "DOUBLE", 22050, 1, 0.99),
    ("speech.flac", "FLAC", "PCM_16", 22050, 1, 0.99),
    ("speech.ogg", "OGG", "VORBIS", 22050, 1, 0.9),
    ("speech.mp3", "MP3", "MPEG_LAYER_III", 22050, 1, 0.9),
    ("stereo.wav", "WAV", "PCM_16", 22050, 2, 0.99),
    ("rate8k.wav", "WAV", "PCM_16", 8000, 1, 0.9),
    ("rate44k.wav", "WAV", "PCM_16", 44100, 1, 0.99),
    ("rate96k.flac", "FLAC", "PCM_24", 96000, 1, 0.99),
    ("surround.wav", "WAV", "FLOAT", 48000, 6, 0.99),
]


@pytest.mark.parametrize(("name", "container", "subtype", "rate", "channels", "min_similarity"), CASES)
def test_every_format_loads_as_16k_mono(tmp_path, speech, name, container, subtype, rate, channels, min_similarity):
    if container not in soundfile.available_formats():
        pytest.skip(f"libsndfile here cannot write {container}")
    samples, source_rate = speech
    signal = samples if rate == source_rate else soxr.resample(samples, source_rate, rate)
    if channels > 1:
        gains = np.linspace(1.0, 0.4, channels, dtype=np.float32)
        signal = signal[:, None] * gains[None, :]
    path = tmp_path / name
    soundfile.write(path, signal * 0.9, rate, subtype=subtype, format=container)

    loaded = load_audio(path)

    assert loaded.sample_rate == 16000 and loaded.samples.dtype == np.float32 and loaded.samples.ndim == 1
    assert loaded.original_rate == rate and loaded.channels == channels and loaded.path == path
    expected_duration = samples.size / source_rate
    assert loaded.duration == pytest.approx(expected_duration, abs=0.06)
    assert loaded.samples.size == pytest.approx(expected_duration * 16000, abs=0.06 * 16000)
    reference = soxr.resample(samples, source_rate, 16000)
    assert _similarity(loaded.samples, reference) >= min_similarity
    assert float(np.abs(loaded.samples).max()) <= 1.0 + 1e-6


def test_silence_and_steady_noise_hold_no_speech(tmp_path, speech):
    rng = np.random.default_rng(3)
    silent = tmp_path / "silent.wav"
    soundfile.write(silent, np.zeros(32000, dtype=np.float32), 16000)
    hiss = tmp_path / "hiss.wav"
    soundfile.write(hiss, (rng.standard_normal(32000) * 0.01).astype(np.float32), 16000)
    assert not has_speech(load_audio(silent))
    assert not has_speech(load_audio(hiss))
    samples, rate = speech
    voiced = tmp_path / "voiced.wav"
    soundfile.write(voiced, samples, rate)
    assert has_speech(load_audio(voiced))


def _bad_files(tmp_path: Path, speech) -> dict[str, Path]:
    samples, rate = speech
    good = tmp_path / "good.wav"
    soundfile.write(good, samples, rate)
    files = {"missing": tmp_path / "nope.wav", "directory": tmp_path}
    files["empty"] = tmp_path / "empty.wav"
    files["empty"].write_bytes(b"")
    files["garbage"] = tmp_path / "garbage.wav"
    files["garbage"].write_bytes(np.random.default_rng(1).bytes(4096))
    files["truncated header"] = tmp_path / "truncated.wav"
    files["truncated header"].write_bytes(good.read_bytes()[:30])
    files["no frames"] = tmp_path / "noframes.wav"
    soundfile.write(files["no frames"], np.zeros(0, dtype=np.float32), 16000)
    files["text"] = tmp_path / "notes.mp3"
    files["text"].write_text("this is not audio\n" * 50)
    return files


def test_bad_files_raise_audio_error_naming_the_file(tmp_path, speech):
    for case, path in _bad_files(tmp_path, speech).items():
        with pytest.raises(AudioError) as caught:
            load_audio(path)
        assert str(path) in str(caught.value), case
    assert issubclass(AudioError, InputFileError)


def test_loudness_envelope_follows_speech_and_silence(tmp_path, speech):
    samples, rate = speech
    pause = np.zeros(rate, dtype=np.float32)
    path = tmp_path / "speech_then_pause.wav"
    soundfile.write(path, np.concatenate([samples, pause]), rate)
    loaded = load_audio(path)
    fps = 24
    envelope = loudness_envelope(loaded, fps)
    assert envelope.shape == (int(np.floor(loaded.duration * fps)) + 1,)
    assert envelope.dtype == np.float32 and envelope.min() >= 0.0 and envelope.max() <= 1.0
    speech_frames = envelope[: int(samples.size / rate * fps) - 2]
    pause_frames = envelope[-fps // 2 :]
    assert pause_frames.max() == 0.0
    assert np.percentile(speech_frames, 90) > 0.8
    quieter = audio_module.from_samples(loaded.samples * 0.1, 16000)
    assert np.abs(loudness_envelope(quieter, fps) - envelope).max() < 0.05  # the level is relative to the recording


def test_long_audio_is_cut_at_pauses(speech):
    samples, rate = speech
    mono16 = soxr.resample(samples, rate, 16000).astype(np.float32)
    pause = np.zeros(8000, dtype=np.float32)
    long = audio_module.from_samples(np.concatenate([np.concatenate([mono16, pause])] * 30), 16000)
    chunks = speech_chunks(long, max_seconds=30.0)
    assert len(chunks) >= 3
    assert chunks[0].start == 0 and chunks[-1].end == long.samples.size
    for before, after in zip(chunks, chunks[1:]):
        assert before.end == after.start
        cut = long.samples[after.start - 800 : after.start + 800]
        assert np.abs(cut).max() == 0.0  # cut inside a pause
    assert all((c.end - c.start) / 16000 <= 30.0 + 1e-9 for c in chunks)
