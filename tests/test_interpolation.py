"""Markers → weights: eq. 7.4, the dominance model, and the guarantees."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usdface.errors import EditError, VisemeSetError
from usdface.interpolation import interpolators, register_interpolator, viseme_weights
from usdface.interpolation.cohen_massaro import default_parameters
from usdface.interpolation.guarantees import FLICKER_THRESHOLD, widen_short_keys
from usdface.interpolation.timeline import build_timeline
from usdface.visemes import VisemeMarker, viseme_set

FD16 = viseme_set("fd16")
COLUMNS = [v for v in FD16.visemes if v != FD16.rest]
METHODS = ["linear", "cohen_massaro"]


def marker(name: str, viseme: str, start: float, duration: float, **extra) -> VisemeMarker:
    return VisemeMarker(name, viseme, start, duration, **extra)


def column(name: str) -> int:
    return COLUMNS.index(name)


def test_registry():
    assert interpolators()[:2] == ("linear", "cohen_massaro")
    register_interpolator("hold", lambda timeline, n, times: np.zeros((len(times), n)))
    assert "hold" in interpolators()
    markers = [marker("a", "AA", 0.0, 1.0)]
    assert viseme_weights(markers, COLUMNS, 10, 10, method="hold").sum() == 0.0


def test_linear_is_eq_7_4_from_each_viseme_toward_the_next():
    markers = [marker("a", "AA", 0.0, 0.5), marker("o", "OW", 0.5, 0.5), marker("s", "sil", 1.0, 0.5)]
    weights = viseme_weights(markers, ["AA", "OW"], fps=10, n_frames=15)
    t = np.arange(15) / 10
    expected_aa = np.where(t < 0.5, 1 - t / 0.5, 0.0)
    expected_ow = np.where(t < 0.5, t / 0.5, np.where(t < 1.0, 1 - (t - 0.5) / 0.5, 0.0))
    np.testing.assert_allclose(weights[:, 0], expected_aa, atol=1e-6)
    np.testing.assert_allclose(weights[:, 1], expected_ow, atol=1e-6)
    assert weights.dtype == np.float32 and weights.shape == (15, 2)


def test_dropped_marker_is_skipped_and_its_time_shared():
    def weights(reduction: str) -> np.ndarray:
        markers = [marker("a", "AA", 0.0, 0.4), marker("t", "LTD", 0.4, 0.2, reduction=reduction), marker("o", "OW", 0.6, 0.4)]
        return viseme_weights(markers, COLUMNS, fps=100, n_frames=100)

    dropped, kept = weights("dropped"), weights("kept")
    assert dropped[:, column("LTD")].max() == 0.0 and kept[:, column("LTD")].max() == pytest.approx(1.0)
    # AA now spans 0-0.5 s (half the dropped 0.2 s), OW 0.5-1.0 s: at 0.45 s, eq. 7.4 gives 0.1 / 0.9.
    assert dropped[45, column("AA")] == pytest.approx(1 - 0.45 / 0.5, abs=1e-5)
    assert dropped[45, column("OW")] == pytest.approx(0.45 / 0.5, abs=1e-5)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("fps", [24, 30, 60])
def test_every_bilabial_gets_a_closed_frame_even_below_a_frame(method, fps):
    markers = [
        marker("sil_start", "sil", 0.0, 0.2),
        marker("w000_p00", "AA", 0.2, 0.15),
        marker("w000_p01", "MBP", 0.35, 0.008),
        marker("w000_p02", "AA", 0.358, 0.2),
        marker("w001_p00", "MBP", 0.558, 0.012, intensity=0.6),
        marker("w001_p01", "OW", 0.57, 0.3),
        marker("w001_p02", "MBP", 0.87, 0.2),
        marker("sil_w001", "sil", 1.07, 0.3),
    ]
    n_frames = int(1.37 * fps)
    quiet = np.full(n_frames, 0.2)
    for articulation in (None, quiet):
        weights = viseme_weights(markers, COLUMNS, fps, n_frames, method=method, articulation=articulation)
        others = np.delete(weights, column("MBP"), axis=1).max(axis=1)
        closed = np.flatnonzero((others <= 0.01) & (weights[:, column("MBP")] > 0.5))
        # one closed frame per bilabial, near each marker, at its intensity
        for m in markers:
            if m.viseme == "MBP":
                near = closed[np.abs(closed / fps - (m.start + m.duration / 2)) <= max(m.duration / 2, 1.0 / fps) + 0.5 / fps]
                assert len(near) >= 1, (m.name, closed / fps)
                assert weights[near, column("MBP")].max() >= 0.99 * m.intensity


def random_markers(seed: int, count: int, shortest: float, longest: float) -> list[VisemeMarker]:
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(shortest, longest, count)
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    names = rng.choice(FD16.visemes, count)
    return [marker(f"ph{i:04d}", str(names[i]), float(starts[i]), float(lengths[i]), intensity=float(rng.uniform(0.3, 1.5))) for i in range(count)]


@pytest.mark.parametrize("method", METHODS)
def test_no_flicker_and_weights_in_range(method):
    markers = random_markers(3, 400, 0.002, 0.09)
    fps = 24
    n_frames = int(markers[-1].end * fps) + 2
    weights = viseme_weights(markers, COLUMNS, fps, n_frames, method=method)
    assert weights.min() >= 0.0 and weights.max() <= 1.0
    active = weights > FLICKER_THRESHOLD
    before = np.vstack([np.zeros((1, len(COLUMNS)), bool), active[:-1]])
    after = np.vstack([active[1:], np.zeros((1, len(COLUMNS)), bool)])
    isolated = active & ~before & ~after
    # the only single-frame activations allowed are the guaranteed closures
    rows, columns = np.nonzero(isolated)
    assert set(columns.tolist()) <= {column("MBP")}
    others = np.delete(weights[rows], column("MBP"), axis=1)
    assert others.size == 0 or others.max() == 0.0


def test_short_keys_are_widened_to_a_frame_or_folded():
    markers = random_markers(5, 300, 0.001, 0.06)
    fps = 30
    timeline = build_timeline(markers, COLUMNS, FD16)
    widened = widen_short_keys(timeline, 1.0 / fps)
    lengths = widened.end - widened.start
    assert np.all((lengths >= 1.0 / fps - 1e-9) | widened.closed)
    assert np.allclose(widened.end[:-1], widened.start[1:])
    assert 0 < len(widened) < len(timeline)
    assert widened.start[0] >= 0.0 and widened.end[-1] >= timeline.end[-1]


def test_a_sub_frame_viseme_is_shown_for_a_whole_frame_not_as_a_weak_pop():
    markers = [marker("a", "AA", 0.0, 0.3), marker("th", "TH", 0.3, 0.005), marker("o", "OW", 0.305, 0.3)]
    weights = viseme_weights(markers, COLUMNS, fps=24, n_frames=15)
    assert weights[:, column("TH")].max() >= 0.5
    assert np.count_nonzero(weights[:, column("TH")] > FLICKER_THRESHOLD) >= 2


def test_intensity_and_articulation_scale_the_weights():
    markers = [marker("a", "AA", 0.0, 0.5, intensity=0.5), marker("o", "OW", 0.5, 0.5)]
    full = viseme_weights(markers, COLUMNS, fps=20, n_frames=20)
    assert full[0, column("AA")] == pytest.approx(0.5)
    half = viseme_weights(markers, COLUMNS, fps=20, n_frames=20, articulation=np.full(20, 0.5))
    np.testing.assert_allclose(half, full * 0.5, atol=1e-6)
    loud = [marker("a", "AA", 0.0, 0.5, intensity=3.0)]
    assert viseme_weights(loud, COLUMNS, fps=20, n_frames=10).max() == 1.0


def test_cohen_massaro_matches_the_dominance_formula_and_anticipates():
    markers = [marker("s0", "sil", 0.0, 0.5), marker("o", "OW", 0.5, 0.2), marker("s1", "sil", 0.7, 0.5)]
    fps = 20
    weights = viseme_weights(markers, COLUMNS, fps, 24, method="cohen_massaro")
    p = default_parameters()

    def dominance(m: VisemeMarker, t: float) -> float:
        centre, tau = m.start + m.duration / 2, None
        if t < centre:
            tau = p.anticipation_share * m.duration + p.anticipation_base
        else:
            tau = p.carryover_share * m.duration + p.carryover_base
        return p.magnitude[m.viseme] * math.exp(-((abs(t - centre) / tau) ** p.exponent))

    for frame in (9, 12, 15):
        t = frame / fps
        total = sum(dominance(m, t) for m in markers) + p.floor
        assert weights[frame, column("OW")] == pytest.approx(dominance(markers[1], t) / total, rel=1e-5)
    # rounding starts earlier than it lingers: 0.15 s before the centre beats 0.15 s after
    assert weights[9, column("OW")] > weights[15, column("OW")] > 0.0


def test_bad_markers_and_arguments_raise_typed_errors():
    overlapping = [marker("a", "AA", 0.0, 0.5), marker("b", "OW", 0.4, 0.5)]
    with pytest.raises(EditError, match="markers a .* and b .* overlap"):
        viseme_weights(overlapping, COLUMNS, 24, 24)
    with pytest.raises(VisemeSetError, match="unknown viseme 'ZZ'"):
        viseme_weights([marker("a", "ZZ", 0.0, 0.5)], COLUMNS, 24, 24, viseme_set="fd16")
    with pytest.raises(VisemeSetError, match="no registered viseme set"):
        viseme_weights([marker("a", "ZZ", 0.0, 0.5)], COLUMNS, 24, 24)
    with pytest.raises(VisemeSetError, match="has no weight column"):
        viseme_weights([marker("a", "AA", 0.0, 0.5)], ["OW"], 24, 24)
    with pytest.raises(VisemeSetError, match="unknown interpolation method"):
        viseme_weights([], COLUMNS, 24, 24, method="cubic")
    with pytest.raises(VisemeSetError, match="articulation"):
        viseme_weights([], COLUMNS, 24, 24, articulation=np.ones(3))
    with pytest.raises(VisemeSetError, match="fps"):
        viseme_weights([], COLUMNS, 0, 24)
    assert viseme_weights([], COLUMNS, 24, 5).shape == (5, len(COLUMNS))


def test_other_sets_are_inferred_from_their_names():
    markers = [marker("a", "closed", 0.0, 0.1), marker("b", "oval", 0.1, 0.3), marker("c", "sil", 0.4, 0.2)]
    madsen = viseme_set("madsen4")
    weights = viseme_weights(markers, madsen.visemes, fps=30, n_frames=18)
    assert weights[:, madsen.visemes.index("closed")].max() == 1.0
    assert weights[:, madsen.visemes.index("oval")].max() > 0.9
    # rest has a column here (it was asked for): silence markers fill it
    assert weights[-3:, madsen.visemes.index("sil")].max() > 0.0
