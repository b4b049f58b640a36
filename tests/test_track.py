"""PhonemeTrack: invariants and round trips."""

from __future__ import annotations

import pytest

from usdface.track import SILENCE, PhonemeSegment, PhonemeTrack, fill_silence


def _track() -> PhonemeTrack:
    segments = fill_silence(
        [PhonemeSegment("HH", 0.1, 0.15, "hello", 0, -1), PhonemeSegment("AH", 0.15, 0.2, "hello", 0, 0),
         PhonemeSegment("W", 0.3, 0.4, "world", 1)],
        duration=0.5,
    )
    return PhonemeTrack(segments, 0.5, "tts", engine="test", transcript="hello world")


def test_silence_fills_gaps_and_ends():
    phonemes = [s.phoneme for s in _track()]
    assert phonemes == [SILENCE, "HH", "AH", SILENCE, "W", SILENCE]
    assert _track().words() == ["hello", "world"]


def test_json_round_trip_and_tsv_header():
    track = _track().with_warning("note")
    assert PhonemeTrack.from_json(track.to_json()) == track
    assert track.to_tsv().splitlines()[0] == "phoneme\tstart\tend\tword\tword_index\tstress\tconfidence"


def test_overlapping_or_inverted_segments_are_rejected():
    with pytest.raises(ValueError, match="before the previous"):
        PhonemeTrack((PhonemeSegment("A", 0, 0.2), PhonemeSegment("B", 0.1, 0.3)), 1.0, "tts")
    with pytest.raises(ValueError, match="ends before"):
        PhonemeTrack((PhonemeSegment("A", 0.2, 0.1),), 1.0, "tts")
    with pytest.raises(ValueError, match="past the audio"):
        PhonemeTrack((PhonemeSegment("A", 0.0, 2.0),), 1.0, "tts")
