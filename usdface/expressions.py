"""Expression keys layered over speech: blinks, brow raises, hand-set expressions.

The thesis's faces blink and raise their eyebrows at random and smile (mouth
closed) only when told to. An :class:`ExpressionKey` is one such event: it
eases in over ``ramp`` seconds, holds, and eases out, ending at
``start + duration``. :func:`generate_blinks` and
:func:`generate_brow_raises` place generated keys with natural rates and
durations (seeded: the same seed and duration give the same keys, with the
same stable names); :func:`expression_weights` turns keys into per-frame
channel weights, added together and clamped to [0, 1].

>>> keys = generate_blinks(30.0, seed=1)
>>> keys == generate_blinks(30.0, seed=1), all(2.0 <= b.start - a.start for a, b in zip(keys, keys[1:]))
(True, True)
>>> weights = expression_weights(keys, ["blink"], fps=24, n_frames=720)
>>> float(weights.max())
1.0
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .errors import EditError
from .phonemes import PhonemeClass, phoneme_class
from .track import PhonemeTrack
from .visemes.sets import IDENTIFIER

Origin = Literal["manual", "generated"]

# Spontaneous blinking: Bentivoglio A. R. et al., "Analysis of blink rate
# patterns in normal subjects", Movement Disorders 12(6):1028-1034, 1997:
# mean 17 blinks/min at rest, 26/min in conversation, 4.5/min reading, with
# wide spread between people; i.e. a blink every ~2-4 s while talking, with
# gaps up to ~10 s. A blink lasts 100-400 ms (Schiffman H. R., "Sensation and
# Perception", 5th ed., Wiley 2001; BioNumbers BNID 100706), most of it the
# slower opening.
BLINK_MEAN_INTERVAL = 3.5
BLINK_INTERVAL_RANGE = (2.0, 10.0)
BLINK_DURATION_MEDIAN = 0.15
BLINK_DURATION_RANGE = (0.1, 0.4)

# Eyebrow raises accompany speech as conversational signals and mark
# emphasis, starting slightly before the accented syllable (Ekman P., "About
# brows: emotional and conversational signals", in von Cranach et al.
# (eds.), Human Ethology, Cambridge UP, 1979; Cavé C. et al., "About the
# relationship between eyebrow movements and F0 variations", ICSLP 1996;
# Krahmer E., Swerts M., "The effects of visual beats on prosodic
# prominence", J. Memory and Language 57(3), 2007). They are far rarer than
# blinks; a raise lasts a few hundred milliseconds to about a second.
BROW_MEAN_INTERVAL = 7.0
BROW_INTERVAL_RANGE = (3.0, 20.0)
BROW_DURATION_RANGE = (0.4, 1.0)
BROW_LEAD = 0.1
BROW_EMPHASIS_CHANCE = 0.35


@dataclass(frozen=True)
class ExpressionKey:
    """One expression event on the channel ``expression``."""

    name: str
    expression: str
    start: float
    duration: float
    weight: float = 1.0
    ramp: float = 0.1
    origin: Origin = "generated"

    def __post_init__(self) -> None:
        if not IDENTIFIER.match(self.name):
            raise EditError(f"expression key name {self.name!r} is not a valid prim identifier")
        if not all(math.isfinite(v) for v in (self.start, self.duration, self.weight, self.ramp)):
            raise EditError(f"expression key {self.name}: start, duration, weight and ramp must be finite")
        if self.duration <= 0 or self.weight < 0 or self.ramp < 0:
            raise EditError(f"expression key {self.name}: needs duration > 0, weight >= 0, ramp >= 0")
        if self.origin not in ("manual", "generated"):
            raise EditError(f"expression key {self.name}: origin must be 'manual' or 'generated', not {self.origin!r}")

    @property
    def end(self) -> float:
        return self.start + self.duration


def generate_blinks(
    duration: float,
    seed: int,
    *,
    expression: str = "blink",
    mean_interval: float = BLINK_MEAN_INTERVAL,
    interval_range: tuple[float, float] = BLINK_INTERVAL_RANGE,
    duration_median: float = BLINK_DURATION_MEDIAN,
    duration_range: tuple[float, float] = BLINK_DURATION_RANGE,
) -> tuple[ExpressionKey, ...]:
    """Blinks over ``duration`` seconds: gaps of the minimum plus a gamma-distributed extra, log-normal lengths."""
    rng = np.random.default_rng(seed)
    keys: list[ExpressionKey] = []
    time = rng.uniform(0.3, 1.0) * mean_interval
    while True:
        length = float(np.clip(duration_median * math.exp(rng.normal(0.0, 0.35)), *duration_range))
        if time + length > duration:
            break
        keys.append(ExpressionKey(f"{expression}_{len(keys):03d}", expression, time, length, 1.0, 0.45 * length))
        time += _gap(rng, mean_interval, interval_range)
    return tuple(keys)


def generate_brow_raises(
    duration: float,
    seed: int,
    emphasis: Sequence[float] | None = None,
    *,
    expression: str = "browRaise",
    mean_interval: float = BROW_MEAN_INTERVAL,
    interval_range: tuple[float, float] = BROW_INTERVAL_RANGE,
    duration_range: tuple[float, float] = BROW_DURATION_RANGE,
    emphasis_chance: float = BROW_EMPHASIS_CHANCE,
    weight: float = 0.7,
) -> tuple[ExpressionKey, ...]:
    """Brow raises over ``duration`` seconds.

    With ``emphasis`` (times of emphasised syllables, e.g. from
    :func:`emphasis_times`) a raise starts :data:`BROW_LEAD` s before some of
    them (each with ``emphasis_chance``, at least the smallest interval
    apart); without, at random gaps.
    """
    rng = np.random.default_rng(seed)
    low = interval_range[0]
    if emphasis is None:
        starts, time = [], rng.uniform(0.3, 1.0) * mean_interval
        while time < duration:
            starts.append(time)
            time += _gap(rng, mean_interval, interval_range)
    else:
        starts, last = [], -math.inf
        for moment in sorted(emphasis):
            chosen = rng.random() < emphasis_chance
            if chosen and moment - BROW_LEAD - last >= low:
                starts.append(max(moment - BROW_LEAD, 0.0))
                last = starts[-1]
    keys: list[ExpressionKey] = []
    for start in starts:
        length = float(rng.uniform(*duration_range))
        if start + length <= duration:
            keys.append(ExpressionKey(f"{expression}_{len(keys):03d}", expression, start, length, weight, 0.35 * length))
    return tuple(keys)


def emphasis_times(track: PhonemeTrack) -> tuple[float, ...]:
    """Start times of each word's primary-stressed vowel (stress 1) in ``track``."""
    times: dict[int, float] = {}
    for segment in track:
        if segment.stress == 1 and segment.word_index >= 0 and phoneme_class(segment.phoneme) in (PhonemeClass.UNITARY, PhonemeClass.DIPHTHONG):
            times.setdefault(segment.word_index, segment.start)
    return tuple(times[i] for i in sorted(times))


def expression_weights(keys: Sequence[ExpressionKey], channels: Sequence[str], fps: float, n_frames: int) -> np.ndarray:
    """(n_frames, len(channels)) float32 weights: keys eased in/out (smoothstep), added, clamped to [0, 1].

    Every key reaches its full weight on the frame nearest its middle, so a
    blink shorter than its ramps at a low frame rate still closes the eyes.
    """
    if not fps > 0 or n_frames < 0:
        raise EditError(f"need fps > 0 and n_frames >= 0 (got fps={fps}, n_frames={n_frames})")
    column_of = {name: index for index, name in enumerate(channels)}
    weights = np.zeros((n_frames, len(channels)), dtype=np.float64)
    for key in keys:
        if key.expression not in column_of:
            raise EditError(f"expression key {key.name}: the face has no channel {key.expression!r} ({' '.join(channels)})")
        first = max(int(math.ceil(key.start * fps)), 0)
        last = min(int(math.floor(key.end * fps)), n_frames - 1)
        if first > last:
            continue
        times = np.arange(first, last + 1) / fps
        ramp = min(key.ramp, key.duration / 2)
        envelope = np.ones_like(times) if ramp == 0 else np.minimum(_smoothstep((times - key.start) / ramp), _smoothstep((key.end - times) / ramp))
        middle = int(np.clip(round((key.start + key.end) / 2 * fps), first, last)) - first
        envelope[middle] = 1.0
        weights[first : last + 1, column_of[key.expression]] += key.weight * envelope
    return np.clip(weights, 0.0, 1.0).astype(np.float32)


def _gap(rng: np.random.Generator, mean: float, bounds: tuple[float, float]) -> float:
    """A gap of at least ``bounds[0]``: the minimum plus a gamma-distributed extra, clipped to ``bounds[1]``."""
    low, high = bounds
    shape = 1.2
    return float(min(low + rng.gamma(shape, max(mean - low, 0.0) / shape), high))


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)
