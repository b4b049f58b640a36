"""Markers and weights from real espeak-ng speech: stable names, every bilabial closed."""

from __future__ import annotations

import numpy as np
import pytest

from usdface.errors import UsdFaceError
from usdface.interpolation import interpolators, viseme_weights
from usdface.visemes import markers_from_phonemes, viseme_set

speech = pytest.importorskip("usdface.speech", reason="the speech front end is not importable")

LINE = "Bob bought a map, maybe for my mum."


@pytest.fixture(scope="module")
def tracks():
    try:
        return speech.synthesize(LINE), speech.synthesize(LINE)
    except UsdFaceError as error:
        pytest.skip(f"espeak-ng synthesis unavailable: {error}")


def test_regenerating_the_same_line_keeps_the_marker_names(tracks):
    first, second = tracks
    for level in (1, 3):
        names = [m.name for m in markers_from_phonemes(first, "fd16", level)]
        assert names == [m.name for m in markers_from_phonemes(second, "fd16", level)]
        assert len(set(names)) == len(names) and all(n.isidentifier() for n in names)


@pytest.mark.parametrize("level", [1, 3, 4])
def test_every_bilabial_of_real_speech_closes_on_a_frame(tracks, level):
    track = tracks[0]
    markers = markers_from_phonemes(track, "fd16", level)
    chosen = viseme_set({1: "fd16", 3: "fd10", 4: "madsen4"}[level])
    columns = [v for v in chosen.visemes if v != chosen.rest]
    closed = columns.index(chosen.closed)
    bilabials = [m for m in markers if m.viseme == chosen.closed and not m.is_dropped]
    assert len(bilabials) >= 8  # Bob 2, bought 1, map 2, maybe 2, my 1, mum 2 (less any merged)
    for fps in (24, 60):
        n_frames = int(np.ceil(track.duration * fps))
        for method in interpolators()[:2]:
            weights = viseme_weights(markers, columns, fps, n_frames, method=method)
            others = np.delete(weights, closed, axis=1).max(axis=1)
            shut = np.flatnonzero((weights[:, closed] >= 0.99) & (others <= 0.01)) / fps
            for m in bilabials:
                assert np.any(np.abs(shut - (m.start + m.duration / 2)) <= m.duration / 2 + 1.0 / fps), (m.name, fps, method)
