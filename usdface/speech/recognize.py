"""Phone recognition without a transcript (pocketsphinx allphone mode).

Used when there is no transcript, and as the fallback when forced alignment
fails or the transcript does not match the audio. Recognised phones have no
words; their confidence is the measured phone accuracy of allphone mode.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from .. import phonemes
from ..track import SILENCE, PhonemeSegment, PhonemeTrack, Source, fill_silence
from . import sphinx
from .audio import Audio, load_audio
from .calibration import calibration, corrected_times
from .chunking import has_speech, silent_frames, speech_chunks

NO_SPEECH_WARNING = "no speech found in the audio; the track is silence"


def engine_name(mode: str) -> str:
    """The track ``engine`` string for a pocketsphinx mode."""
    return f"pocketsphinx {sphinx.version()} {mode}"


def recognition_segments(phones: Sequence[sphinx.Phone], offset: float) -> list[PhonemeSegment]:
    """Segments of recognised phones starting ``offset`` seconds into the audio."""
    confidence = calibration().recognition_confidence
    segments = []
    for phone, (start, end) in zip(phones, corrected_times(phones, "recognition", offset)):
        if phone.phoneme == SILENCE:
            segments.append(PhonemeSegment(SILENCE, start, end))
        else:
            segments.append(PhonemeSegment(phone.phoneme, start, end, stress=phonemes.default_stress(phone.phoneme), confidence=confidence))
    return segments


def finish(segments: Sequence[PhonemeSegment], audio: Audio) -> tuple[PhonemeSegment, ...]:
    """Segments clamped to the audio, adjacent silences merged, gaps filled with ``SIL``."""
    kept: list[PhonemeSegment] = []
    for segment in segments:
        start, end = min(segment.start, audio.duration), min(segment.end, audio.duration)
        if end <= start:
            continue
        if kept and segment.is_silence and kept[-1].is_silence:
            kept[-1] = PhonemeSegment(SILENCE, kept[-1].start, end)
        else:
            kept.append(PhonemeSegment(segment.phoneme, start, end, segment.word, segment.word_index, segment.stress, segment.confidence))
    return fill_silence(kept, audio.duration)


def silent_track(audio: Audio, source: Source, transcript: str = "") -> PhonemeTrack:
    """An all-``SIL`` track for audio without speech, with a warning saying so."""
    mode = "allphone" if source == "recognition" else source
    return PhonemeTrack(fill_silence([], audio.duration), audio.duration, source, engine_name(mode),
                        transcript, audio.path, (NO_SPEECH_WARNING,))


def recognize_audio(audio: Audio) -> PhonemeTrack:
    """Recognise the phones of loaded audio (long audio in pieces cut at pauses)."""
    silent = silent_frames(audio)
    if not has_speech(audio, silent):
        return silent_track(audio, "recognition")
    segments: list[PhonemeSegment] = []
    cmn = None  # each piece starts from the mean the last one left
    for chunk in speech_chunks(audio, silent=silent):
        segments.extend(recognition_segments(sphinx.recognize_phones(chunk.pcm16(audio), cmn), chunk.offset))
        cmn = sphinx.cepstral_mean()
    return PhonemeTrack(finish(segments, audio), audio.duration, "recognition", engine_name("allphone"), "", audio.path)


def recognize(audio_path: str | os.PathLike[str]) -> PhonemeTrack:
    """Recognise the phones of an audio file without a transcript."""
    return recognize_audio(load_audio(audio_path))
