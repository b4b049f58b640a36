"""flite (Debian ``flite``) as a text-to-speech engine.

flite writes the audio and prints each phone with its end time
(``-psdur``). Phones are labelled with words and stress by matching them to
the words' dictionary pronunciations (:func:`usdface.speech.g2p.label_phones`).
The kal voices report times past the end of their audio (about 0.11 s in the
final pause); every time is clamped to the audio, which keeps the track
exact. Long text goes to flite in runs of sentences, one utterance each.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import soundfile

from .. import phonemes
from ..errors import ConfigurationError, OptionError, SpeechEngineError, TextError
from ..track import SILENCE, PhonemeSegment
from . import g2p
from . import text as text_module
from .synthesis import Speech, SpeechEngine, register

if TYPE_CHECKING:
    from .lexicon import Lexicon

log = logging.getLogger(__name__)

DEFAULT_VOICE = "slt"
NORMAL_RATE = 175.0  # words per minute, the same scale as espeak-ng
_LIMITED_DOMAIN_VOICES = {"awb_time"}
_TIMEOUT_S = 600
# flite's time grows faster than the length of one utterance: long text is
# spoken in runs of whole sentences of about this many characters, in parallel.
_MAX_PIECE_CHARS = 1_500


def _executable() -> str:
    found = shutil.which("flite")
    if not found:
        raise ConfigurationError("the flite program is not installed (Debian: apt install flite)")
    return found


def parse_psdur(output: str) -> list[tuple[str, float]]:
    """flite's ``-psdur`` output as (phone, end time in seconds) pairs.

    >>> parse_psdur("pau:0.164 hh:0.255 ax:0.304\\n")
    [('pau', 0.164), ('hh', 0.255), ('ax', 0.304)]
    """
    pairs = []
    for item in output.split():
        name, _, end = item.rpartition(":")
        if not name:
            continue
        try:
            pairs.append((name, float(end)))
        except ValueError:
            continue
    return pairs


class FliteEngine(SpeechEngine):
    """The flite text-to-speech engine (voices slt, awb, rms, kal, kal16).

    ``rate`` is in words per minute (175 normal), ``pitch`` 0–100 (50 normal), ``volume`` 0–200.
    """

    name = "flite"
    default_voice = DEFAULT_VOICE

    @cached_property
    def version(self) -> str:
        result = subprocess.run([_executable(), "--version"], capture_output=True, text=True, timeout=60)
        for word in result.stdout.split():
            if word.startswith("flite-"):
                return word.removeprefix("flite-")
        return "?"

    @cached_property
    def _voices(self) -> tuple[str, ...]:
        result = subprocess.run([_executable(), "-lv"], capture_output=True, text=True, timeout=60)
        listed = result.stdout.split(":", 1)[-1].split()
        return tuple(v for v in listed if v not in _LIMITED_DOMAIN_VOICES)

    def voices(self) -> tuple[str, ...]:
        return self._voices

    def speak(self, text: str, voice: str, *, rate: float | None, pitch: float | None, volume: float | None,
              lexicon: Lexicon | None = None) -> Speech:
        if lexicon is not None:
            used = [word for word in text_module.words(text) if word in lexicon]
            if used:
                raise OptionError(f"flite cannot be given a pronunciation, so it cannot say {', '.join(map(repr, dict.fromkeys(used)))} "
                                  "as the lexicon says; speak with espeak-ng, which can")
        if voice not in self.voices():
            raise OptionError(f"flite has no voice {voice!r}; known: {', '.join(self.voices())}")
        if volume is not None and not 0 <= volume <= 200:
            raise OptionError(f"flite volume must be between 0 and 200, got {volume}")
        plain = text_module.normalise(text)
        command = [_executable(), "-voice", voice, *self._features(rate, pitch)]
        texts = _pieces(plain)
        with ThreadPoolExecutor(max_workers=min(len(texts), os.cpu_count() or 1)) as pool:
            pieces = list(pool.map(lambda piece: self._run(command, piece), texts))
        sample_rate = pieces[0][1]
        pcm = np.concatenate([p for p, _, _ in pieces])
        phones: list[tuple[str, float]] = []
        offset = 0
        for piece_pcm, _, piece_phones in pieces:
            # Clamp each piece's times to its own audio before shifting them.
            limit = piece_pcm.size / sample_rate
            phones.extend((name, (offset + min(end, limit) * sample_rate) / sample_rate) for name, end in piece_phones)
            offset += piece_pcm.size
        if volume is not None:
            pcm = np.clip(np.round(pcm.astype(np.float64) * volume / 100.0), -32768, 32767).astype(np.int16)
        if pcm.size == 0 or not any(p != "pau" for p, _ in phones):
            raise TextError(f"flite produced no speech for {text!r}")
        segments = track_segments(phones, plain, sample_rate, pcm.size)
        return Speech(pcm, sample_rate, segments, f"flite {self.version} voice {voice}", plain)

    @staticmethod
    def _run(command: list[str], text: str) -> tuple[np.ndarray, int, list[tuple[str, float]]]:
        """Synthesise one piece of text as one utterance: (pcm, rate, phones)."""
        with tempfile.TemporaryDirectory(prefix="usdface-flite-") as scratch:
            wav = Path(scratch) / "out.wav"
            result = subprocess.run([*command, "-psdur", "-t", text, "-o", str(wav)], capture_output=True, text=True, timeout=_TIMEOUT_S)
            if result.returncode != 0 or not wav.is_file():
                raise SpeechEngineError(f"flite failed ({result.returncode}): {result.stderr.strip()[:300]}")
            pcm, sample_rate = soundfile.read(wav, dtype="int16")
        return (pcm[:, 0] if pcm.ndim > 1 else pcm), sample_rate, parse_psdur(result.stdout)

    @staticmethod
    def _features(rate: float | None, pitch: float | None) -> list[str]:
        features: list[str] = []
        if rate is not None:
            if not 80 <= rate <= 450:
                raise OptionError(f"flite rate must be between 80 and 450 words per minute, got {rate}")
            features += ["--setf", f"duration_stretch={NORMAL_RATE / rate:.4f}"]
        if pitch is not None:
            if not 0 <= pitch <= 100:
                raise OptionError(f"flite pitch must be between 0 and 100, got {pitch}")
            features += ["--setf", f"f0_shift={2.0 ** ((pitch - 50.0) / 50.0):.4f}"]
        return features


def _pieces(text: str, limit: int = _MAX_PIECE_CHARS) -> list[str]:
    """``text`` in runs of whole sentences of at most ``limit`` characters (one flite call each).

    >>> _pieces("One. Two. Three.", limit=9)
    ['One. Two.', 'Three.']
    """
    pieces: list[str] = []
    for sentence in re.split(r"(?<=[.?!])\s+", text):
        if pieces and len(pieces[-1]) + 1 + len(sentence) <= limit:
            pieces[-1] += " " + sentence
        else:
            pieces.append(sentence)
    return pieces


def track_segments(phones: list[tuple[str, float]], plain: str, sample_rate: int, samples: int) -> list[PhonemeSegment]:
    """Timed, word-labelled phonemes from flite's (phone, end time) list.

    Times snap to whole samples and are clamped to the audio.
    """
    names = [phonemes.from_flite(p) for p, _ in phones]
    words = text_module.words(plain)
    labels = g2p.label_phones(names, words)
    segments: list[PhonemeSegment] = []
    start = 0
    for name, (_, end_time), (word_index, stress) in zip(names, phones, labels):
        end = min(max(int(round(end_time * sample_rate)), start), samples)
        if end > start:
            word = words[word_index] if 0 <= word_index < len(words) else ""
            if name == SILENCE:
                segments.append(PhonemeSegment(SILENCE, start / sample_rate, end / sample_rate))
            else:
                segments.append(PhonemeSegment(name, start / sample_rate, end / sample_rate, word, word_index, stress))
        start = end
    return segments


register(FliteEngine())
