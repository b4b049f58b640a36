"""Expression keys: seeded blinks and brow raises, eased additive weights."""

from __future__ import annotations

import numpy as np
import pytest

from usdface.errors import EditError
from usdface.expressions import (
    BLINK_DURATION_RANGE,
    BLINK_INTERVAL_RANGE,
    BROW_INTERVAL_RANGE,
    BROW_LEAD,
    ExpressionKey,
    emphasis_times,
    expression_weights,
    generate_blinks,
    generate_brow_raises,
)
from usdface.track import PhonemeSegment, PhonemeTrack


def test_blinks_are_seeded_with_natural_rates_and_lengths():
    blinks = generate_blinks(600.0, seed=11)
    assert blinks == generate_blinks(600.0, seed=11)
    assert blinks != generate_blinks(600.0, seed=12)
    gaps = np.diff([b.start for b in blinks])
    assert gaps.min() >= BLINK_INTERVAL_RANGE[0] - 1e-9 and gaps.max() <= BLINK_INTERVAL_RANGE[1] + 1e-9
    assert gaps.std() > 0.5  # irregular, not a metronome
    lengths = [b.duration for b in blinks]
    assert min(lengths) >= BLINK_DURATION_RANGE[0] and max(lengths) <= BLINK_DURATION_RANGE[1]
    per_minute = len(blinks) / 10
    assert 10 <= per_minute <= 30  # between rest and conversation rates
    assert all(b.end <= 600.0 and b.expression == "blink" and b.origin == "generated" for b in blinks)
    assert [b.name for b in blinks[:3]] == ["blink_000", "blink_001", "blink_002"]


def test_brow_raises_at_random_or_on_emphasis():
    random_raises = generate_brow_raises(300.0, seed=4)
    assert random_raises == generate_brow_raises(300.0, seed=4)
    gaps = np.diff([k.start for k in random_raises])
    assert len(random_raises) >= 10 and gaps.min() >= BROW_INTERVAL_RANGE[0] - 1e-9
    emphasis = [1.0 + 0.7 * i for i in range(200)]
    placed = generate_brow_raises(150.0, seed=4, emphasis=emphasis)
    starts = [k.start for k in placed]
    assert all(any(abs(s - (e - BROW_LEAD)) < 1e-9 for e in emphasis) for s in starts)
    assert np.diff(starts).min() >= BROW_INTERVAL_RANGE[0] - 1e-9
    assert 5 <= len(placed) < len(emphasis) / 2


def test_emphasis_times_are_primary_stressed_vowels():
    segments = (
        PhonemeSegment("HH", 0.0, 0.05, "hello", 0, 0),
        PhonemeSegment("AH", 0.05, 0.1, "hello", 0, 0),
        PhonemeSegment("L", 0.1, 0.15, "hello", 0),
        PhonemeSegment("OW", 0.15, 0.3, "hello", 0, 1),
        PhonemeSegment("W", 0.3, 0.35, "world", 1),
        PhonemeSegment("ER", 0.35, 0.5, "world", 1, 1),
        PhonemeSegment("L", 0.5, 0.55, "world", 1),
        PhonemeSegment("D", 0.55, 0.6, "world", 1),
    )
    assert emphasis_times(PhonemeTrack(segments, 0.6, "manual")) == (0.15, 0.35)


def test_weights_ease_in_hold_and_out_and_add_up():
    key = ExpressionKey("smile_000", "smileClosed", 1.0, 1.0, weight=0.8, ramp=0.25, origin="manual")
    weights = expression_weights([key], ["blink", "smileClosed"], fps=100, n_frames=300)
    smile = weights[:, 1]
    assert smile[:100].max() == 0.0 and smile[201:].max() == 0.0 and not weights[:, 0].any()
    assert smile[150] == pytest.approx(0.8)
    x = (1.12 - 1.0) / 0.25  # smoothstep on the way in
    assert smile[112] == pytest.approx(0.8 * x * x * (3 - 2 * x), rel=1e-5)
    assert np.all(np.diff(smile[100:126]) >= 0) and np.all(np.diff(smile[175:201]) <= 0)
    both = expression_weights([key, ExpressionKey("smile_001", "smileClosed", 1.4, 0.5, weight=0.8)], ["smileClosed"], 100, 300)
    assert both.max() == 1.0 and both[130, 0] == pytest.approx(0.8)


def test_a_short_blink_still_closes_the_eyes_at_a_low_frame_rate():
    blink = ExpressionKey("blink_000", "blink", 0.51, 0.1, ramp=0.045)
    weights = expression_weights([blink], ["blink"], fps=24, n_frames=48)
    assert weights.max() == 1.0 and np.count_nonzero(weights) <= 3


def test_bad_keys_raise_edit_errors():
    with pytest.raises(EditError, match="no channel 'frown'"):
        expression_weights([ExpressionKey("f", "frown", 0.0, 1.0)], ["blink"], 24, 24)
    with pytest.raises(EditError, match="duration > 0"):
        ExpressionKey("b", "blink", 0.0, 0.0)
    with pytest.raises(EditError, match="identifier"):
        ExpressionKey("b-1", "blink", 0.0, 0.1)
    with pytest.raises(EditError, match="origin"):
        ExpressionKey("b", "blink", 0.0, 0.1, origin="imported")
