"""Reading audio files into 16 kHz mono float, and measuring speech level.

Any file libsndfile reads (WAV of any sample format, FLAC, OGG, MP3, AIFF …),
mono or multichannel, at any rate, becomes an :class:`Audio` of 16 kHz mono
float32 samples for the recognisers. The file itself stays what the USD
audio prim references. Files are read and resampled in blocks, so memory is
the size of the 16 kHz result however long or wide the input is.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile
import soxr

from ..errors import AudioError, InputLimitError

log = logging.getLogger(__name__)

SAMPLE_RATE = 16_000
# The sample rates read (a header outside this range is corrupt or not speech).
MIN_SAMPLE_RATE = 8_000
MAX_SAMPLE_RATE = 192_000
# The longest recording read, in seconds: 3 hours.
MAX_DURATION_S = 3 * 3600.0
_DITHER_SEED = 16_000
_BLOCK_FRAMES = 1 << 16

# loudness_envelope: a recording whose loud frames are below this (dBFS) is
# silence; otherwise levels map from its loud-frame level (1) down over this
# many dB (0).
_SILENT_DBFS = -60.0
_RANGE_DB = 40.0


@dataclass(frozen=True, eq=False)
class Audio:
    """Samples of one file as 16 kHz mono float32, with what the file was."""

    samples: np.ndarray
    sample_rate: int
    original_rate: int
    channels: int
    duration: float
    path: Path | None = None

    def pcm16(self) -> bytes:
        """The samples as dithered little-endian 16-bit PCM (see :func:`pcm16`)."""
        return pcm16(self.samples)


def pcm16(samples: np.ndarray) -> bytes:
    """Float samples as little-endian 16-bit PCM for pocketsphinx, with a fixed-seed dither.

    Digital silence (runs of exact zeros, as TTS engines write) makes
    pocketsphinx's log energy meaningless and can stop an alignment; a
    Gaussian dither of one least significant bit prevents that. The seed is
    fixed, so the same samples always give the same bytes.

    >>> len(pcm16(np.zeros(10, dtype=np.float32)))
    20
    """
    noise = np.random.default_rng(_DITHER_SEED).standard_normal(samples.size)
    scaled = np.clip(samples, -1.0, 1.0) * 32767.0 + noise
    return np.clip(np.round(scaled), -32768, 32767).astype("<i2").tobytes()


def load_audio(path: str | os.PathLike[str]) -> Audio:
    """Read any common audio file as 16 kHz mono float32.

    Raises :class:`~usdface.errors.AudioError` when the file is missing, empty,
    unreadable or corrupt, holds no samples, has a sample rate outside
    :data:`MIN_SAMPLE_RATE`..:data:`MAX_SAMPLE_RATE`, and
    :class:`~usdface.errors.InputLimitError` when it is longer than
    :data:`MAX_DURATION_S`.
    """
    path = Path(path)
    if not path.is_file():
        raise AudioError(f"audio file not found: {path}")
    if path.stat().st_size == 0:
        raise AudioError(f"audio file is empty (0 bytes): {path}")
    try:
        with soundfile.SoundFile(path) as handle:
            rate, channels, frames = handle.samplerate, handle.channels, handle.frames
            _check_header(path, rate, frames)
            samples = _read_resampled(handle, rate)
    except (soundfile.LibsndfileError, RuntimeError, ValueError) as exc:
        raise AudioError(f"cannot read audio file {path}: {exc}") from exc
    if samples.size == 0 or frames == 0:
        raise AudioError(f"audio file holds no samples: {path}")
    if not np.all(np.isfinite(samples)):
        raise AudioError(f"audio file holds non-finite samples (NaN or infinity): {path}")
    duration = frames / rate if frames > 0 else samples.size / SAMPLE_RATE
    log.debug("read %s: %d Hz, %d channel(s), %.3f s", path, rate, channels, duration)
    return Audio(samples, SAMPLE_RATE, rate, channels, duration, path)


def _check_header(path: Path, rate: int, frames: int) -> None:
    if not MIN_SAMPLE_RATE <= rate <= MAX_SAMPLE_RATE:
        raise AudioError(
            f"{path} says its sample rate is {rate:,} Hz; usdface reads {MIN_SAMPLE_RATE:,} to {MAX_SAMPLE_RATE:,} Hz "
            "(the header may be corrupt: resave the file)"
        )
    if frames / rate > MAX_DURATION_S:
        raise InputLimitError(
            f"{path} is {frames / rate / 3600:.1f} hours long; usdface reads recordings of at most "
            f"{MAX_DURATION_S / 3600:g} hours: split it into scenes"
        )


def from_samples(samples: np.ndarray, sample_rate: int, path: Path | None = None) -> Audio:
    """An :class:`Audio` from samples in memory (mono, or frames x channels).

    >>> a = from_samples(np.zeros(8000, dtype=np.float32), 8000)
    >>> a.samples.shape, a.duration
    ((16000,), 1.0)
    """
    samples = np.asarray(samples, dtype=np.float32)
    channels = 1 if samples.ndim == 1 else samples.shape[1]
    mono = samples if samples.ndim == 1 else samples.mean(axis=1, dtype=np.float32)
    resampled = mono if sample_rate == SAMPLE_RATE else soxr.resample(mono, sample_rate, SAMPLE_RATE).astype(np.float32)
    return Audio(resampled, SAMPLE_RATE, sample_rate, channels, mono.size / sample_rate, path)


def _read_resampled(handle: soundfile.SoundFile, rate: int) -> np.ndarray:
    """Read ``handle`` block by block, mixing down to mono and resampling.

    The result is written into one array sized from the file's frame count,
    so the peak memory is about the 16 kHz result, not twice it.
    """
    stream = None if rate == SAMPLE_RATE else soxr.ResampleStream(rate, SAMPLE_RATE, 1, dtype="float32")
    expected = max(int(math.ceil(max(handle.frames, 0) * SAMPLE_RATE / rate)) + 64, 0)
    out = np.empty(expected, dtype=np.float32)
    filled = 0
    while True:
        block = handle.read(_BLOCK_FRAMES, dtype="float32", always_2d=True)
        last = block.shape[0] < _BLOCK_FRAMES
        mono = block.mean(axis=1, dtype=np.float32) if block.shape[1] > 1 else block[:, 0]
        piece = mono if stream is None else stream.resample_chunk(np.ascontiguousarray(mono), last=last)
        if filled + piece.size > out.size:  # the header understated the length
            out = np.concatenate([out[:filled], np.empty(max(piece.size, out.size // 2), dtype=np.float32)])
        out[filled : filled + piece.size] = piece
        filled += piece.size
        if last:
            break
    return out[:filled]


def frame_levels_db(samples: np.ndarray, sample_rate: int, hop: float, window: float) -> np.ndarray:
    """RMS level in dBFS of windows of ``window`` seconds centred every ``hop`` seconds.

    Window ``k`` is centred at ``k * hop``; there are ``floor(duration / hop) + 1``.
    Energy is summed in 1 ms blocks (window edges snap to them), a slice at a
    time, so memory stays a small fraction of the audio's however long it is.

    >>> levels = frame_levels_db(np.ones(1600, dtype=np.float32), 16000, 0.05, 0.05)
    >>> levels.shape, bool(np.allclose(levels, 0.0, atol=1e-3))
    ((3,), True)
    """
    samples = np.asarray(samples)
    block = max(1, sample_rate // 1000)
    energies = []
    for first in range(0, samples.size, block * 65536):
        piece = samples[first : first + block * 65536].astype(np.float64)
        piece = np.pad(piece, (0, -piece.size % block))
        energies.append(np.square(piece).reshape(-1, block).sum(axis=1))
    cumulative = np.concatenate(([0.0], *energies)).cumsum() if energies else np.zeros(1)
    blocks = cumulative.size - 1
    count = int(math.floor(samples.size / sample_rate / hop + 1e-9)) + 1
    half = max(1.0, window * sample_rate / 2)
    centres = np.arange(count) * hop * sample_rate
    lo = np.clip(np.floor((centres - half) / block), 0, blocks).astype(np.int64)
    hi = np.clip(np.ceil((centres + half) / block), 0, blocks).astype(np.int64)
    hi = np.maximum(hi, np.minimum(lo + 1, blocks))
    energy = (cumulative[hi] - cumulative[lo]) / np.maximum((hi - lo) * block, 1)
    return 10.0 * np.log10(np.maximum(energy, 1e-12))


def loudness_envelope(audio: Audio, fps: float) -> np.ndarray:
    """Speech level per animation frame, 0 (silence) to 1 (loud speech).

    Frame ``f`` is at ``f / fps`` seconds; there are ``floor(duration * fps) + 1``
    frames. The level is the RMS over a window of one frame (at least 20 ms)
    in dB, relative to a loud frame of this recording (its 98th percentile):
    that level is 1 and 40 dB below it is 0, so a quiet recording articulates
    as fully as a loud one. Audio whose loud frames are below -60 dBFS is
    silence, all 0.

    >>> env = loudness_envelope(from_samples(np.zeros(16000, dtype=np.float32), 16000), 24)
    >>> env.shape, float(env.max())
    ((25,), 0.0)
    """
    if not (math.isfinite(fps) and fps > 0):
        raise AudioError(f"the loudness envelope needs a positive frame rate; got {fps}")
    levels = frame_levels_db(audio.samples, audio.sample_rate, 1.0 / fps, max(1.0 / fps, 0.02))
    reference = float(np.percentile(levels, 98))
    if reference < _SILENT_DBFS:
        return np.zeros(levels.shape, dtype=np.float32)
    return np.clip((levels - reference + _RANGE_DB) / _RANGE_DB, 0.0, 1.0).astype(np.float32)
