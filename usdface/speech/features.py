"""pocketsphinx's own acoustic front end, called in process, and the model's features.

:func:`cepstra` runs the MFCC front end compiled into the pocketsphinx
extension (``fe_*`` in its shared library, through :mod:`ctypes`) with the
settings a :class:`pocketsphinx.Decoder` uses for the bundled en-us model:
that model's ``feat.params`` (25 filters over 130-6800 Hz, DCT-II, lifter 22,
spectral noise removal) and the decoder's defaults for the rest. The frames are
the ones ``Decoder.process_raw(..., full_utt=True)`` computes, bit for bit,
including the final partial frame. Every call makes a fresh front end, so the
noise estimate never carries over from one call to the next.

:func:`model_features` turns cepstra into the model's ``1s_c_d_dd``
vectors as pocketsphinx's batch feature computation does: batch cepstral
mean normalisation, then cepstra, first and second differences, with the
normalised first and last frames repeated past the ends of the utterance.
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

import numpy as np

from ..errors import SpeechEngineError

SAMPLE_RATE = 16_000
CEPSTRA = 13

#: The front-end settings of a pocketsphinx Decoder for ``en-us/en-us``: its
#: feat.params (lowerf, upperf, nfilt, transform, lifter, remove_noise) and
#: the decoder's defaults for everything else. The frame rate is set per call.
FRONT_END: dict[str, Any] = {
    "samprate": SAMPLE_RATE,
    "wlen": 0.025625,
    "nfft": 0,  # the smallest power of two holding a window: 512
    "alpha": 0.97,
    "dither": False,
    "remove_dc": False,
    "remove_noise": True,
    "transform": "dct",
    "lifter": 22,
    "ncep": CEPSTRA,
    "nfilt": 25,
    "lowerf": 130.0,
    "upperf": 6800.0,
    "doublebw": False,
    "unit_area": True,
    "round_filters": True,
    "logspec": False,
    "smoothspec": False,
    "warp_type": "inverse_linear",
    "input_endian": "little",
    "verbose": False,
}

_c_int16_p = ctypes.POINTER(ctypes.c_int16)
_c_int32_p = ctypes.POINTER(ctypes.c_int32)


@functools.cache
def _library() -> ctypes.CDLL:
    """Load the pocketsphinx extension's shared library and declare the functions used."""
    from pocketsphinx import _pocketsphinx

    lib = ctypes.CDLL(_pocketsphinx.__file__)
    void_p, c_char_p = ctypes.c_void_p, ctypes.c_char_p
    signatures: dict[str, tuple[Any, list[Any]]] = {
        "ps_config_init": (void_p, [void_p]),
        "ps_config_free": (ctypes.c_int, [void_p]),
        "ps_config_set_str": (void_p, [void_p, c_char_p, c_char_p]),
        "ps_config_set_int": (void_p, [void_p, c_char_p, ctypes.c_long]),
        "ps_config_set_float": (void_p, [void_p, c_char_p, ctypes.c_double]),
        "ps_config_set_bool": (void_p, [void_p, c_char_p, ctypes.c_int]),
        "fe_init_auto_r": (void_p, [void_p]),
        "fe_free": (ctypes.c_int, [void_p]),
        "fe_start_utt": (ctypes.c_int32, [void_p]),
        "fe_get_output_size": (ctypes.c_int, [void_p]),
        # (fe, int16 const **inout_spch, size_t *inout_nsamps, mfcc_t **buf_cep, int32 *inout_nframes)
        "fe_process_frames_int16": (
            ctypes.c_int,
            [void_p, ctypes.POINTER(_c_int16_p), ctypes.POINTER(ctypes.c_size_t), void_p, _c_int32_p],
        ),
        # (fe, mfcc_t *out_cepvector, int32 *out_nframes)
        "fe_end_utt": (ctypes.c_int32, [void_p, void_p, _c_int32_p]),
    }
    for name, (restype, argtypes) in signatures.items():
        try:
            function = getattr(lib, name)
        except AttributeError:
            raise SpeechEngineError(f"this pocketsphinx build ({_pocketsphinx.__file__}) does not export its front end's "
                                    f"{name}; usdface needs a pocketsphinx 5 wheel that does") from None
        function.restype = restype
        function.argtypes = argtypes
    return lib


def _config(lib: ctypes.CDLL, frame_rate: int) -> int:
    """A new pocketsphinx configuration holding :data:`FRONT_END` at ``frame_rate``."""
    config = lib.ps_config_init(None)
    if not config:
        raise MemoryError("pocketsphinx could not allocate a configuration")
    for name, value in {**FRONT_END, "frate": frame_rate}.items():
        key = name.encode()
        if isinstance(value, bool):
            done = lib.ps_config_set_bool(config, key, int(value))
        elif isinstance(value, int):
            done = lib.ps_config_set_int(config, key, value)
        elif isinstance(value, float):
            done = lib.ps_config_set_float(config, key, value)
        else:
            done = lib.ps_config_set_str(config, key, str(value).encode())
        if not done:
            lib.ps_config_free(config)
            raise RuntimeError(f"pocketsphinx rejected the front-end setting {name}={value!r}")
    return config


def _front_end(lib: ctypes.CDLL, frame_rate: int) -> int:
    """A fresh pocketsphinx front end (``fe_t *``); the caller frees it with ``fe_free``."""
    config = _config(lib, frame_rate)
    try:
        fe = lib.fe_init_auto_r(config)
    finally:
        lib.ps_config_free(config)  # the front end holds its own reference
    if not fe:
        raise ValueError(f"pocketsphinx's front end cannot run at {frame_rate} frames per second")
    return fe


def _as_int16(samples: np.ndarray) -> np.ndarray:
    """Samples as contiguous int16: floats in [-1, 1] scaled by 32767 and clipped, integers clipped."""
    array = np.asarray(samples)
    if array.ndim != 1:
        raise ValueError(f"expected mono samples (a 1-D array), got shape {array.shape}")
    if array.dtype == np.int16:
        return np.ascontiguousarray(array)
    if np.issubdtype(array.dtype, np.floating):
        scaled = np.multiply(array, 32767.0, dtype=np.float64)
        np.clip(scaled, -32768.0, 32767.0, out=scaled)
        np.rint(scaled, out=scaled)
        scaled[np.isnan(scaled)] = 0.0
        return scaled.astype(np.int16)
    if np.issubdtype(array.dtype, np.integer) or array.dtype == np.bool_:
        return np.clip(array.astype(np.int64), -32768, 32767).astype(np.int16)
    raise TypeError(f"expected int16 or float samples, got {array.dtype}")


def _check_frame_rate(frame_rate: int) -> None:
    """Refuse frame rates pocketsphinx's front end cannot run (its shift must be 2 to 410 samples)."""
    if not isinstance(frame_rate, (int, np.integer)) or isinstance(frame_rate, bool) or frame_rate < 1:
        raise ValueError(f"frame_rate must be a positive whole number, got {frame_rate!r}")
    shift = int(SAMPLE_RATE / frame_rate + 0.5)  # as fe_init_auto_r rounds it
    window = int(FRONT_END["wlen"] * SAMPLE_RATE + 0.5)
    if not 2 <= shift <= window:
        raise ValueError(f"frame_rate {frame_rate} gives a shift of {shift} samples; "
                         f"pocketsphinx's front end needs 2 to {window}")


def cepstra(samples: np.ndarray, frame_rate: int = 100) -> np.ndarray:
    """(T, 13) float32 cepstra of 16 kHz mono audio by pocketsphinx's own front end.

    ``samples`` is an int16 array, or floats in [-1, 1] (scaled by 32767,
    rounded and clipped, never wrapped); other integers are clipped to int16.
    ``frame_rate`` frames per second: 100 is the model's 10 ms shift, 200
    gives 5 ms shifts (pocketsphinx's ``-frate``); the window stays 25.6 ms.
    The frames are those of ``Decoder.process_raw(samples, full_utt=True)``:
    the whole 410-sample windows every ``shift = round(16000 / frame_rate)``
    samples, then the zero-filled window pocketsphinx's end of utterance
    makes of the samples left after them; ``2 + (n - 410) // shift`` frames
    for ``n >= 410`` samples, one for fewer, none for none.

    >>> cepstra(np.zeros(0, dtype=np.int16)).shape
    (0, 13)
    """
    pcm = _as_int16(samples)
    _check_frame_rate(frame_rate)
    if pcm.size == 0:
        return np.zeros((0, CEPSTRA), dtype=np.float32)
    lib = _library()
    fe = _front_end(lib, int(frame_rate))
    try:
        width = lib.fe_get_output_size(fe)
        if width != CEPSTRA:
            raise RuntimeError(f"pocketsphinx's front end gives {width} values a frame, not {CEPSTRA}")
        n_samples = ctypes.c_size_t(pcm.size)
        n_frames = ctypes.c_int32(0)
        # With no output buffer, fe_process_frames_int16 only counts the whole windows.
        lib.fe_process_frames_int16(fe, None, ctypes.byref(n_samples), None, ctypes.byref(n_frames))
        whole = n_frames.value
        out = np.empty((whole + 1, width), dtype=np.float32)  # one more row for the partial window
        rows = np.arange(whole + 1, dtype=np.uintp) * np.uintp(out.strides[0]) + np.uintp(out.ctypes.data)
        speech = ctypes.cast(ctypes.c_void_p(pcm.ctypes.data), _c_int16_p)
        lib.fe_start_utt(fe)
        if lib.fe_process_frames_int16(fe, ctypes.byref(speech), ctypes.byref(n_samples), rows.ctypes.data,
                                       ctypes.byref(n_frames)) < 0:
            raise RuntimeError("pocketsphinx's front end failed")
        whole = n_frames.value
        tail = ctypes.c_int32(0)
        lib.fe_end_utt(fe, int(rows[whole]), ctypes.byref(tail))
    finally:
        lib.fe_free(fe)
    return out[: whole + tail.value]


def model_features(cepstra: np.ndarray, step: int = 1) -> np.ndarray:
    """(T, 39) float32 ``1s_c_d_dd`` features of (T, 13) cepstra, as pocketsphinx computes them in batch.

    First batch cepstral mean normalisation (pocketsphinx's ``cmn batch``, no
    variance normalisation): the mean of all 13 coefficients, c0 included,
    over the frames whose c0 is not negative (pocketsphinx skips those as
    zero-energy frames; over all frames when none qualifies, where
    pocketsphinx would divide by zero), summed in float32 frame by frame as
    pocketsphinx sums it, is subtracted from every frame. Then each frame is
    ``[c, d, dd]`` with ``d[t] = c[t+2s] - c[t-2s]`` and
    ``dd[t] = (c[t+3s] - c[t-s]) - (c[t+s] - c[t-3s])`` for ``s = step``,
    the normalised first and last frames standing in for frames beyond the
    ends. ``step=2`` at 200 frames per second spans the same time as
    ``step=1`` at 100.

    >>> model_features(np.zeros((0, 13), dtype=np.float32)).shape
    (0, 39)
    """
    c = np.asarray(cepstra, dtype=np.float32)
    if c.ndim != 2:
        raise ValueError(f"expected (frames, coefficients) cepstra, got shape {c.shape}")
    if not isinstance(step, (int, np.integer)) or isinstance(step, bool) or step < 1:
        raise ValueError(f"step must be a positive whole number, got {step!r}")
    frames, width = c.shape
    if frames == 0:
        return np.zeros((0, 3 * width), dtype=np.float32)
    counted = c[c[:, 0] >= 0]
    if len(counted) == 0:
        counted = c
    # np.cumsum adds in order, in float32, exactly as cmn.c's running sum does.
    mean = np.cumsum(counted, axis=0, dtype=np.float32)[-1] / np.float32(len(counted))
    normalised = c - mean
    reach = 3 * step
    padded = np.concatenate([np.repeat(normalised[:1], reach, axis=0), normalised,
                             np.repeat(normalised[-1:], reach, axis=0)])

    def shifted(offset: int) -> np.ndarray:
        return padded[reach + offset: reach + offset + frames]

    out = np.empty((frames, 3 * width), dtype=np.float32)
    out[:, :width] = normalised
    np.subtract(shifted(2 * step), shifted(-2 * step), out=out[:, width: 2 * width])
    np.subtract(shifted(3 * step) - shifted(-step), shifted(step) - shifted(-3 * step), out=out[:, 2 * width:])
    return out
