"""Viseme weights for a long shot at 60 fps: usdface's vectorised interpolators vs a naive per-frame Python loop."""

from __future__ import annotations

import bisect

import numpy as np

from usdface.interpolation import viseme_weights
from usdface.phonemes import inventory
from usdface.track import PhonemeSegment, PhonemeTrack
from usdface.visemes import markers_from_phonemes, viseme_set

from .harness import Row, best_time

FPS = 60


def synthetic_track(seconds: float, seed: int = 7) -> PhonemeTrack:
    """Random phonemes of 40-160 ms in words of 2-6 phonemes, a 0.3 s silence every ~10 words."""
    rng = np.random.default_rng(seed)
    phonemes = [p for p in inventory() if p not in ("AX", "YU")]
    segments, time, word = [], 0.0, 0
    while time < seconds - 1.0:
        for _ in range(int(rng.integers(2, 7))):
            length = float(rng.uniform(0.04, 0.16))
            segments.append(PhonemeSegment(str(rng.choice(phonemes)), time, time + length, f"word{word}", word))
            time += length
        word += 1
        if word % 10 == 0:
            time += 0.3
    return PhonemeTrack(tuple(segments), seconds, "manual")


def naive_linear(markers, columns: list[str], fps: float, n_frames: int) -> np.ndarray:
    """Eq. 7.4 one frame at a time in Python, dropped time shared at the midpoint as ours (no guarantees)."""
    kept = [m for m in markers if m.reduction != "dropped"]
    starts = [m.start for m in kept]
    ends = [m.end for m in kept]
    for k in range(len(kept) - 1):
        if ends[k] < starts[k + 1]:
            ends[k] = starts[k + 1] = 0.5 * (ends[k] + starts[k + 1])
    weights = np.zeros((n_frames, len(columns)), dtype=np.float32)
    index = {name: i for i, name in enumerate(columns)}
    for frame in range(n_frames):
        t = frame / fps
        k = bisect.bisect_right(starts, t) - 1
        if k < 0:
            continue
        length = ends[k] - starts[k]
        u = min(max((t - starts[k]) / length, 0.0), 1.0) if length > 0 else 1.0
        if kept[k].viseme in index:
            weights[frame, index[kept[k].viseme]] += (1.0 - u) * kept[k].intensity
        if k + 1 < len(kept) and kept[k + 1].viseme in index:
            weights[frame, index[kept[k + 1].viseme]] += u * kept[k + 1].intensity
    return weights


def run(quick: bool) -> list[Row]:
    seconds = 60 if quick else 3600
    track = synthetic_track(seconds)
    n_frames = int(seconds * FPS)
    columns = [v for v in viseme_set("fd10").visemes if v != "sil"]  # level 3 uses fd10

    t_markers = best_time(lambda: markers_from_phonemes(track, "fd16", 3), repeat=1)
    markers = markers_from_phonemes(track, "fd16", 3)
    t_linear = best_time(lambda: viseme_weights(markers, columns, FPS, n_frames, "linear"), repeat=3)
    t_dominance = best_time(lambda: viseme_weights(markers, columns, FPS, n_frames, "cohen_massaro"), repeat=3)
    t_naive = best_time(lambda: naive_linear(markers, columns, FPS, n_frames), repeat=1)

    ours = viseme_weights(markers, columns, FPS, n_frames, "linear")
    naive = naive_linear(markers, columns, FPS, n_frames)
    agree = float(np.mean(np.all(np.abs(ours - naive) < 1e-4, axis=1)))

    case = f"{seconds // 60} min @ {FPS} fps, {len(track):,} phonemes -> {len(markers):,} markers (level 3) x {len(columns)} visemes"
    return [
        Row(
            "interpolation",
            case,
            metrics={
                "markers_s": t_markers,
                "linear_s": t_linear,
                "cohen_massaro_s": t_dominance,
                "naive_loop_s": t_naive,
                "frames_equal_to_naive": agree,
            },
            ratios={"naive/linear": t_naive / t_linear, "naive/cohen_massaro": t_naive / t_dominance},
            note="ours include the guarantee passes, the naive loop does not; frames_equal_to_naive = share of frames identical to the loop (the rest are guarantee fixes)",
        )
    ]
