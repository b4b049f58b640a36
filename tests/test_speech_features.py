"""The in-process pocketsphinx front end and model features against pocketsphinx itself, on real audio."""

from __future__ import annotations

import ctypes
import shutil
from pathlib import Path

import numpy as np
import pocketsphinx
import pytest
import soundfile

from usdface.speech import features
from usdface.speech.features import cepstra, model_features

TESTDATA = Path("/usr/share/pocketsphinx/test/data")
GOFORWARD = TESTDATA / "goforward.raw"
LIBRIVOX = TESTDATA / "librivox" / "sense_and_sensibility_01_austen_64kb-0880.wav"
FLITE_SENTENCE = "The birch canoe slid on the smooth planks."


def _testdata(path: Path) -> np.ndarray:
    if not path.is_file():
        pytest.skip(f"pocketsphinx-testdata is not installed ({path} missing); apt install pocketsphinx-testdata")
    if path.suffix == ".raw":
        return np.fromfile(path, dtype="<i2")
    samples, rate = soundfile.read(path, dtype="int16")
    assert rate == 16_000 and samples.ndim == 1
    return samples


@pytest.fixture(scope="module")
def goforward() -> np.ndarray:
    return _testdata(GOFORWARD)


@pytest.fixture(scope="module")
def flite_speech(tmp_path_factory) -> np.ndarray:
    """A flite sentence as the dithered 16-bit PCM the project gives pocketsphinx."""
    if shutil.which("flite") is None:
        pytest.skip("flite is not installed")
    from usdface.speech import synthesize
    from usdface.speech.audio import load_audio

    wav = tmp_path_factory.mktemp("features") / "birch.wav"
    synthesize(FLITE_SENTENCE, wav, engine="flite")
    return np.frombuffer(load_audio(wav).pcm16(), dtype="<i2")


def _aligned(text: str, frame_rate: int, feed) -> tuple[pocketsphinx.Decoder, list[tuple]]:
    """A fresh decoder aligned to ``text`` over what ``feed`` gives it, and its word segments."""
    decoder = pocketsphinx.Decoder(lm=None, loglevel="FATAL", frate=frame_rate)
    decoder.set_align_text(text)
    decoder.start_utt()
    feed(decoder)
    decoder.end_utt()
    return decoder, [(s.word, s.start_frame, s.end_frame, s.ascore, s.lscore) for s in decoder.seg()]


def _assert_decodes_like_raw_audio(samples: np.ndarray, text: str, frame_rate: int) -> np.ndarray:
    cep = cepstra(samples, frame_rate)
    assert cep.dtype == np.float32 and cep.shape[1] == 13 and np.isfinite(cep).all()
    raw, from_raw = _aligned(text, frame_rate, lambda d: d.process_raw(samples.astype("<i2").tobytes(), full_utt=True))
    ours, from_ours = _aligned(text, frame_rate, lambda d: d.process_cep(cep.tobytes(), full_utt=True))
    words = [w.split("(")[0] for w, *_ in from_raw if not w.startswith("<")]
    assert words == text.split()  # a real alignment, not a failed search
    assert from_ours == from_raw  # same words, frames and acoustic scores
    assert ours.hyp().score == raw.hyp().score
    # ps_get_n_frames() reports one more than the frames it searched.
    assert len(cep) == raw.n_frames() - 1 == ours.n_frames() - 1
    # Both decoders normalised with the same batch cepstral mean, which model_features also finds.
    assert ours.get_cmn() == raw.get_cmn()
    pocketsphinx_mean = np.array([float(v) for v in raw.get_cmn().split(",")])
    counted = cep[cep[:, 0] >= 0]
    np.testing.assert_allclose(counted.mean(axis=0), pocketsphinx_mean, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(cep[:, :] - model_features(cep)[:, :13], np.broadcast_to(pocketsphinx_mean, cep.shape),
                               rtol=1e-4, atol=1e-4)
    return cep


@pytest.mark.parametrize("frame_rate", [100, 200])
def test_cepstra_decode_exactly_like_raw_audio(goforward, frame_rate):
    cep = _assert_decodes_like_raw_audio(goforward, "go forward ten meters", frame_rate)
    assert len(cep) == 2 + (len(goforward) - 410) // (16_000 // frame_rate)


def test_cepstra_of_recorded_speech_decode_like_raw_audio():
    _assert_decodes_like_raw_audio(_testdata(LIBRIVOX), "he was not an ill disposed young man", 100)


def test_cepstra_of_flite_speech_decode_like_raw_audio(flite_speech):
    text = FLITE_SENTENCE.lower().replace(".", "")
    _assert_decodes_like_raw_audio(flite_speech, text, 100)


def test_front_end_settings_are_the_decoders():
    config = pocketsphinx.Decoder(lm=None, loglevel="FATAL").config
    for name, value in features.FRONT_END.items():
        assert config[name] == value, name
    assert config["frate"] == 100 and config["feat"] == "1s_c_d_dd" and config["ceplen"] == 13
    assert config["cmn"] == "batch" and not config["varnorm"] and config["agc"] == "none"
    assert config["warp_params"] is None and not config["dither"]


def _pocketsphinx_features(cep: np.ndarray) -> np.ndarray:
    """1s_c_d_dd features of whole-utterance cepstra by pocketsphinx's own feat.c (batch CMN, no AGC)."""
    lib = ctypes.CDLL(pocketsphinx._pocketsphinx.__file__)
    void_p = ctypes.c_void_p
    lib.feat_init.restype = void_p
    # (type, cmn_type_t cmn, int32 varnorm, agc_type_t agc, int32 breport, int32 cepsize)
    lib.feat_init.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_int32, ctypes.c_int, ctypes.c_int32,
                              ctypes.c_int32]
    lib.feat_array_alloc.restype = ctypes.POINTER(ctypes.POINTER(ctypes.POINTER(ctypes.c_float)))
    lib.feat_array_alloc.argtypes = [void_p, ctypes.c_int32]
    lib.feat_array_free.restype = None
    lib.feat_array_free.argtypes = [void_p]
    lib.feat_free.argtypes = [void_p]
    lib.feat_s2mfc2feat_live.restype = ctypes.c_int32
    lib.feat_s2mfc2feat_live.argtypes = [void_p, void_p, ctypes.POINTER(ctypes.c_int32), ctypes.c_int32, ctypes.c_int32,
                                         void_p]
    work = np.array(cep, dtype=np.float32, order="C")  # feat.c normalises it in place
    frames = len(work)
    cmn_batch, agc_none = 1, 0
    fcb = lib.feat_init(b"1s_c_d_dd", cmn_batch, 0, agc_none, 0, 13)
    out = lib.feat_array_alloc(fcb, frames)
    try:
        rows = np.arange(frames, dtype=np.uintp) * np.uintp(work.strides[0]) + np.uintp(work.ctypes.data)
        count = ctypes.c_int32(frames)
        made = lib.feat_s2mfc2feat_live(fcb, rows.ctypes.data, ctypes.byref(count), 1, 1, ctypes.cast(out, void_p))
        assert made == frames
        return np.ctypeslib.as_array(out[0][0], shape=(frames * 39,)).reshape(frames, 39).copy()
    finally:
        lib.feat_array_free(ctypes.cast(out, void_p))
        lib.feat_free(fcb)


def test_model_features_are_pocketsphinxs_bit_for_bit(goforward):
    cep = cepstra(goforward)
    for frames in (len(cep), 1, 2, 5, 7):
        np.testing.assert_array_equal(model_features(cep[:frames]), _pocketsphinx_features(cep[:frames]))


def _slow_features(cep: np.ndarray, step: int) -> np.ndarray:
    """The 1s_c_d_dd formula frame by frame, in float64, with the ends repeated."""
    c = np.asarray(cep, dtype=np.float64)
    counted = c[c[:, 0] >= 0]
    c = c - (counted if len(counted) else c).mean(axis=0)
    frames = len(c)

    def at(t: int) -> np.ndarray:
        return c[min(max(t, 0), frames - 1)]

    rows = []
    for t in range(frames):
        d = at(t + 2 * step) - at(t - 2 * step)
        dd = (at(t + 3 * step) - at(t - step)) - (at(t + step) - at(t - 3 * step))
        rows.append(np.concatenate([c[t], d, dd]))
    return np.array(rows)


@pytest.mark.parametrize(("frame_rate", "step"), [(100, 1), (200, 2), (100, 3)])
def test_model_features_follow_the_formula(goforward, frame_rate, step):
    cep = cepstra(goforward, frame_rate)
    for frames in (len(cep), 1, 4, 9):
        got = model_features(cep[:frames], step)
        assert got.shape == (frames, 39) and got.dtype == np.float32
        np.testing.assert_allclose(got, _slow_features(cep[:frames], step), rtol=1e-5, atol=2e-4)
    normalised = model_features(cep, step)[:, :13]
    assert np.abs(normalised[cep[:, 0] >= 0].mean(axis=0)).max() < 1e-4


def test_model_features_when_no_frame_has_energy():
    cep = cepstra(np.zeros(8_000, dtype=np.int16))
    assert (cep[:, 0] < 0).all()  # pocketsphinx's batch CMN would divide by zero here
    got = model_features(cep)
    assert np.isfinite(got).all() and np.abs(got[:, :13].mean(axis=0)).max() < 1e-4


def test_odd_input():
    assert cepstra(np.zeros(0, dtype=np.int16)).shape == (0, 13)
    assert cepstra(np.zeros(0, dtype=np.float32)).shape == (0, 13)
    assert model_features(np.zeros((0, 13), dtype=np.float32)).shape == (0, 39)
    noise = (np.random.default_rng(1).standard_normal(2_000) * 2_000).astype(np.int16)
    for samples, frames in [(1, 1), (409, 1), (410, 2), (569, 2), (570, 3), (2_000, 11)]:
        cep = cepstra(noise[:samples])
        assert cep.shape == (frames, 13) and np.isfinite(cep).all(), samples
        assert model_features(cep).shape == (frames, 39)
    assert cepstra(noise[:100], 200).shape == (1, 13)
    # 38 fps would shift past the 410-sample window; 10667 fps shifts by 1 sample, which fe.c asserts against.
    assert cepstra(noise, 39).shape == (1 + 1 + (2_000 - 410) // 410, 13)
    assert cepstra(noise, 10_666).shape == (2 + (2_000 - 410) // 2, 13)
    for bad in (0, -100, 1.5, True, 38, 10_667, 16_000):
        with pytest.raises(ValueError):
            cepstra(noise, bad)
    with pytest.raises(ValueError):
        cepstra(np.zeros((10, 2), dtype=np.int16))
    with pytest.raises(ValueError):
        model_features(np.zeros((5, 13)), 0)


def test_float_audio_is_scaled_and_clipped_not_wrapped(goforward):
    loud = goforward.astype(np.float64) / np.abs(goforward).max() * 4.0  # peaks far past full scale
    for samples in (loud, loud.astype(np.float32)):
        clipped = np.clip(np.rint(samples.astype(np.float64) * 32767.0), -32768, 32767).astype(np.int16)
        assert (clipped == 32767).any() and (clipped == -32768).any()
        np.testing.assert_array_equal(cepstra(samples), cepstra(clipped))
    wrapped = np.rint(loud * 32767.0).astype(np.int64).astype(np.int16)
    assert not np.array_equal(cepstra(loud), cepstra(wrapped))
    odd = np.array([np.nan, np.inf, -np.inf, 0.5, -0.5, 1.0, -1.0])
    np.testing.assert_array_equal(cepstra(odd), cepstra(np.array([0, 32767, -32768, 16384, -16384, 32767, -32767],
                                                                  dtype=np.int16)))
    quiet = goforward.astype(np.float64) / 32767.0
    np.testing.assert_array_equal(cepstra(quiet), cepstra(goforward))


def test_every_call_starts_a_fresh_front_end(goforward):
    first = cepstra(goforward)
    cepstra(goforward[::-1].copy())  # would move a carried-over noise estimate
    np.testing.assert_array_equal(cepstra(goforward), first)


def test_a_minute_of_audio_gives_a_frame_every_10_ms():
    # Its speed, and the memory 2,000 calls leave behind, are measured by benchmarks/bench_speech_speed.py.
    samples = (np.random.default_rng(3).standard_normal(60 * 16_000) * 3_000).astype(np.int16)
    cep = cepstra(samples)
    assert cep.shape == (5_999, 13)
    assert model_features(cep).shape == (5_999, 39)
