"""English keeps its visemes: the markers of a fixed English track, in every set and reduction level, are the ones
usdface made before phones carried articulatory features (``fixtures/english_markers.json``)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from functools import cache
from pathlib import Path

import pytest

from usdface.phonemes import default_stress, inventory
from usdface.track import SILENCE, PhonemeSegment, PhonemeTrack
from usdface.visemes.markers import markers_from_phonemes
from usdface.visemes.sets import viseme_sets

FIXTURE = Path(__file__).parent / "fixtures" / "english_markers.json"
DURATIONS = (0.03, 0.09, 0.05, 0.12, 0.02, 0.07, 0.15, 0.04)  # short ones, so the drop rules fire
# The marker fields the fixture's digests were made of (markers gained ``confidence`` later; checked on its own).
FIXTURE_FIELDS = ("name", "viseme", "start", "duration", "phonemes", "word", "word_index", "intensity", "reduction", "reason")


def english_track() -> PhonemeTrack:
    """Every English phoneme three times over, in words of 2-5 phonemes with a pause after every fifth word."""
    phones = [p for p in inventory() if p != SILENCE]
    segments = [PhonemeSegment(SILENCE, 0.0, 0.2)]
    time, word, count = 0.2, 0, 0
    for pass_ in range(3):
        order = list(reversed(phones)) if pass_ == 1 else phones
        at = 0
        while at < len(order):
            size = 2 + (at + pass_) % 4
            for phone in order[at: at + size]:
                length = DURATIONS[count % len(DURATIONS)]
                segments.append(PhonemeSegment(phone, time, time + length, f"w{word}", word, default_stress(phone)))
                time, count = time + length, count + 1
            word, at = word + 1, at + size
            if word % 5 == 0:
                segments.append(PhonemeSegment(SILENCE, time, time + 0.11))
                time += 0.11
    segments.append(PhonemeSegment(SILENCE, time, time + 0.3))
    return PhonemeTrack(tuple(segments), time + 0.3, "tts")


@cache
def english_markers() -> dict[str, dict[str, str]]:
    """Per ``set/level``: the visemes in order, and a digest of every marker's fields (times, names, drops)."""
    track = english_track()
    found = {}
    for name in viseme_sets():
        for level in (1, 2, 3, 4):
            made = markers_from_phonemes(track, name, reduction=level)
            assert all(m.confidence == 1.0 for m in made)  # the track's phonemes have the default confidence
            markers = [{key: value for key, value in dataclasses.asdict(m).items() if key in FIXTURE_FIELDS} for m in made]
            digest = hashlib.sha256(json.dumps(markers, sort_keys=True).encode()).hexdigest()
            found[f"{name}/{level}"] = {"visemes": " ".join(m["viseme"] for m in markers), "sha256": digest}
    return found


@pytest.mark.parametrize("key", sorted(json.loads(FIXTURE.read_text(encoding="utf-8"))["markers"]))
def test_english_markers_are_todays_in_every_set_and_level(key: str) -> None:
    expected = json.loads(FIXTURE.read_text(encoding="utf-8"))["markers"][key]
    found = english_markers()[key]
    assert found["visemes"] == expected["visemes"]
    assert found["sha256"] == expected["sha256"]


def test_every_builtin_set_is_in_the_fixture() -> None:
    assert {key.partition("/")[0] for key in json.loads(FIXTURE.read_text(encoding="utf-8"))["markers"]} >= {
        "fd16", "fd10", "madsen4", "sapi22", "oculus15", "polly", "preston_blair", "rhubarb"}
