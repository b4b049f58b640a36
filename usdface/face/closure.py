"""Closing the lips and lids of an adapted head explicitly.

Offsets transferred from another face close that face's lips and lids: on a
head whose lips rest parted, or whose eye openings are shaped otherwise, the
carried closing shapes leave a gap or overshoot. After transfer,
:func:`close` measures each closing shape on the adapted head and adds a
smooth correction to its offsets, so it scales with the shape's weight and
with the modifier M of eq. 7.3 like the rest of the offset:

- **Lips** (:func:`lip_closing_shapes`: the closed viseme of each viseme set,
  ``MBP`` in fd16, and ``smileClosed``; on an ARKit face the ``MBP`` recipe).
  The signed vertical gap between the head's upper and lower inner-lip line
  (what :class:`usdface.face.landmarks.FaceProbe` measures at the midline,
  here at every vertex of the upper line against the lower line straight
  below it) is brought to at most :data:`LIP_GAP_MAX`: upper and lower lip
  each move half the excess, vertically, with a falloff over the lip region
  by distance from the line. Lips pressed past each other are allowed as
  far as the source's shape presses them on its own head (ICT-FaceKit's MBP
  recipe: 5.1 mm) with ``overlap="source"``, not at all with ``"none"``. The
  ARKit recipe's correction goes onto the recipe's main shapes that no other
  viseme uses (``mouthPress_L``/``_R``), shared between them as they move
  each vertex.
- **Lids** (``blink``, ``eyeBlink_L``/``_R``, either spelling). Where the
  upper rim stays open (more than :data:`LID_GAP_MAX`, or more than the
  source's own blink leaves there on its own head) or ends more than
  :data:`LID_GAP_MIN` past the lower one, it is taken straight down onto the
  lower rim, and the lid above it follows. Where the transferred rim
  already comes most of the way down, the rim's correction is added with a
  falloff over the lid; where it comes little of the way or rises (the
  source's lids do not fit the head's), the lid near the rim takes the
  rim's whole motion, blending back to the transferred offsets over the lid,
  so it moves as one sheet and cannot fold. The eye corners may drop but
  not rise.

The contours (:class:`Contour`) are chains of head vertices from one mouth or
eye corner to the other; :func:`usdface.face.adapt.adapt` finds them (the
inner-lip line through the lip centres carried from the source; the lid
rims from the head's eye holes, or carried from the source's rims). A head
whose lips are one closed surface (no inner mouth: the upper and lower line
are the same vertices) gets no lip correction: its lips stretch as
transferred. A head whose mouth is filled (triangles across the opening)
is closed like an open one: the filling stretches shut.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .model import FaceTarget, Inbetween
from .transfer import DEFAULT_TOLERANCE

log = logging.getLogger(__name__)

#: The closed lips' signed gap (cm, upper minus lower inner lip) is kept in [LIP_GAP_MIN, LIP_GAP_MAX].
LIP_GAP_MIN = 0.0
LIP_GAP_MAX = 0.05
#: Where the lips' gap is outside that window, it is brought to this gap (cm).
LIP_GAP_GOAL = 0.02
#: A closed lid's signed gap (cm, upper minus lower rim) is kept in [LID_GAP_MIN, LID_GAP_MAX]: no gap left
#: open, and the upper rim may end past the lower one (it covers it from the front) by up to 3 mm.
LID_GAP_MIN = -0.3
LID_GAP_MAX = 0.01
#: Where a lid's gap is outside that window, the upper rim is brought to this gap (cm).
LID_GAP_GOAL = -0.02
#: How far closed lips may overlap: as the source's shape does on the source's own head, or not at all.
OVERLAP_POLICIES = ("source", "none")
#: A blink whose rims are, at the median, within this much (cm) of the closed window is left as transferred
#: (what is left is the sampling of coarse rims: a remeshed head's rim vertices lie off the source's).
LID_TOLERANCE = 0.05
#: Lip correction falloff radius, as a share of the mouth's width.
LIP_RADIUS = 0.3
#: Lid blend radius, as a share of the eye's width.
LID_RADIUS = 0.55
#: Corrections are refined this many times (each measured again on the corrected shape).
PASSES = 3
#: Names of blink shapes and the eyes they close.
BLINKS: Mapping[str, tuple[str, ...]] = {"blink": ("Left", "Right"), "eyeBlinkLeft": ("Left",), "eyeBlinkRight": ("Right",)}
#: Lip-closing shapes besides the viseme sets' closed visemes.
CLOSED_EXPRESSIONS = ("smileClosed",)


@dataclass(frozen=True, eq=False)
class Contour:
    """Upper and lower rim of the mouth or an eye on the head: vertex chains from one corner to the other.

    Entry k of ``upper`` pairs with entry k of ``lower``; the first and last
    entries are the corners. ``radius`` is the correction's reach (cm).
    Elsewhere each upper entry is measured against the lower rim straight
    below it.
    """

    name: str
    upper: np.ndarray
    lower: np.ndarray
    radius: float
    #: (upper, lower) vertices measured as a pair, as a probe does (the upper one an entry of ``upper``).
    probe: tuple[int, int] | None = None
    #: For lids, the gaps (cm) the source's own blink leaves along these rims on its own head, as (share of
    #: the way from the first corner to the last, by X; gap): as much is accepted as closed on the head.
    own_gaps: tuple[np.ndarray, np.ndarray] | None = None


@dataclass
class ClosureReport:
    """What :func:`close` did: per shape, the signed gap (mm) at the probe pair and its range along the contour."""

    shapes: dict[str, dict[str, float | str | bool]] = field(default_factory=dict)

    def summary(self) -> str:
        """Per shape, joined: ``MBP: lip gap 4.54 -> 0.20 mm (along the contour ...)``, or ``..., kept`` where left as it was."""
        parts = []
        for name, entry in self.shapes.items():
            if "note" in entry:
                parts.append(f"{name}: {entry['note']}")
            elif not entry["corrected"]:
                parts.append(f"{name}: {entry['what']} gap {entry['before']:.2f} mm, kept "
                             f"(along the contour {entry['low_before']:.2f}..{entry['high_before']:.2f} mm)")
            else:
                parts.append(f"{name}: {entry['what']} gap {entry['before']:.2f} -> {entry['after']:.2f} mm "
                             f"(along the contour {entry['low_before']:.2f}..{entry['high_before']:.2f} -> "
                             f"{entry['low_after']:.2f}..{entry['high_after']:.2f} mm)")
        return "; ".join(parts)


def lip_closing_shapes(names: Sequence[str]) -> list[str]:
    """The shapes among ``names`` whose meaning is "lips closed"."""
    from ..visemes.sets import BUILTIN_SETS, viseme_set

    closed = {"MBP", *CLOSED_EXPRESSIONS, *(viseme_set(name).closed for name in BUILTIN_SETS)}
    return [name for name in names if name in closed]


def blink_shapes(names: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """{shape: eyes it closes} for the blink shapes among ``names``."""
    from ..visemes.recipes import arkit_name

    return {name: BLINKS[arkit_name(name)] for name in names if arkit_name(name) in BLINKS}


def _polyline(points: np.ndarray, chain: np.ndarray, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance, parameter 0..len-1 along the chain) of each query point's nearest point on the chain."""
    a, b = points[chain[:-1]], points[chain[1:]]
    ab = b - a
    length = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    t = np.clip(np.einsum("qij,ij->qi", query[:, None, :] - a[None], ab) / length, 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    distance = np.linalg.norm(query[:, None, :] - nearest, axis=2)
    segment = np.argmin(distance, axis=1)
    rows = np.arange(query.shape[0])
    return distance[rows, segment], segment + t[rows, segment]


def _falloff(distance: np.ndarray, radius: float) -> np.ndarray:
    x = np.clip(distance / radius, 0.0, 1.0)
    return (1.0 - x * x) ** 2


def _interpolate(values: np.ndarray, parameter: np.ndarray) -> np.ndarray:
    """Values given at chain entries 0..k-1, linearly at fractional parameters."""
    low = np.clip(np.floor(parameter).astype(np.int64), 0, values.shape[0] - 1)
    high = np.minimum(low + 1, values.shape[0] - 1)
    share = (parameter - low)[:, None]
    return values[low] * (1.0 - share) + values[high] * share


@dataclass(frozen=True, eq=False)
class _Field:
    """Head vertices near a contour: which rim each is nearer, how far, and where along it."""

    vertices: np.ndarray
    upper: np.ndarray
    distance: np.ndarray
    parameter: np.ndarray


def _field(points: np.ndarray, contour: Contour) -> _Field:
    rims = points[np.concatenate([contour.upper, contour.lower])]
    box = np.all((points > rims.min(axis=0) - contour.radius) & (points < rims.max(axis=0) + contour.radius), axis=1)
    candidates = np.flatnonzero(box)
    query = points[candidates]
    up_d, up_t = _polyline(points, contour.upper, query)
    lo_d, lo_t = _polyline(points, contour.lower, query)
    upper = up_d <= lo_d
    distance = np.where(upper, up_d, lo_d)
    near = distance < contour.radius
    return _Field(candidates[near], upper[near], distance[near], np.where(upper, up_t, lo_t)[near])


def _across(posed: np.ndarray, contour: Contour) -> np.ndarray:
    """The lower rim's posed point straight below (same X) each inner upper sample."""
    lower = posed[contour.lower]
    order = np.argsort(lower[:, 0], kind="stable")
    x = posed[contour.upper[1:-1], 0]
    across = np.stack([np.interp(x, lower[order, 0], lower[order, axis]) for axis in range(3)], axis=1)
    if contour.probe is not None:
        across[contour.upper[1:-1] == contour.probe[0]] = posed[contour.probe[1]]
    return across


def _gaps(posed: np.ndarray, contour: Contour) -> np.ndarray:
    """Signed vertical gap (upper minus lower rim, at the same X) at each inner upper sample of the contour."""
    return posed[contour.upper[1:-1], 1] - _across(posed, contour)[:, 1]


def _lip_correction(points: np.ndarray, offsets: np.ndarray, contour: Contour, near: _Field, low: float = LIP_GAP_MIN) -> np.ndarray:
    """(n, 3) additive correction bringing the lips' gap of the posed head points + offsets into [low, LIP_GAP_MAX]."""
    posed = points + offsets
    gaps = _gaps(posed, contour)
    shared = np.isin(contour.upper[1:-1], contour.lower)
    pressed = LIP_GAP_GOAL if low >= LIP_GAP_MIN else low  # past the allowed overlap: back to meeting, or to that overlap
    goal = np.where(gaps > LIP_GAP_MAX, LIP_GAP_GOAL, np.where(gaps < low, pressed, gaps))
    excess = np.where(shared, 0.0, gaps - goal)
    move = np.concatenate([[0.0], 0.5 * excess, [0.0]])  # each lip moves half the excess; none at the corners
    # Along the mouth by X: where each nearby vertex's nearest contour point lies.
    at = np.where(near.upper, _interpolate(points[contour.upper], near.parameter)[:, 0], _interpolate(points[contour.lower], near.parameter)[:, 0])
    samples = points[contour.upper, 0]
    order = np.argsort(samples, kind="stable")
    amount = np.interp(at, samples[order], move[order]) * _falloff(near.distance, contour.radius)
    correction = np.zeros_like(points)
    correction[near.vertices, 1] = np.where(near.upper, -amount, amount)
    return correction


def _lid_correction(points: np.ndarray, offsets: np.ndarray, contour: Contour, near: _Field) -> np.ndarray:
    """(n, 3) correction taking the upper-lid rim onto the lower rim, the lid above blended onto the rim's motion."""
    posed = points + offsets
    upper = contour.upper
    goal = offsets[upper].copy()  # the corners keep their transferred offsets, but do not rise: a lid closes downward
    goal[[0, -1], 1] = np.minimum(goal[[0, -1], 1], 0.0)
    gaps = _gaps(posed, contour)
    inner = slice(1, -1)
    low, high, target = _lid_window(points, contour)
    meet = _across(posed, contour)
    meet[:, 1] += target
    meet[:, 0] = posed[upper[inner], 0]  # straight down onto the lower rim, not along it
    meet -= points[upper[inner]]
    outside = (gaps < low) | (gaps > high)
    if abs(float(np.median(gaps - np.clip(gaps, low, high)))) <= LID_TOLERANCE:
        outside[:] = False  # on the whole the lid closes as it should: what is left is the rims' sampling
    goal[inner] = np.where(outside[:, None], meet, offsets[upper[inner]])
    if not outside.any() and np.allclose(goal[[0, -1]], offsets[upper[[0, -1]]]):
        return np.zeros_like(points)
    # How far the transferred rim comes down of the way to the lower rim: most of it (a lid that fits),
    # the correction is added, falling off over the lid; little or none (or it rises), the lid is replaced
    # by the rim's motion near the rim, blending back to the transferred offsets over the lid.
    opening = points[upper[inner], 1] - _across(points, contour)[:, 1]
    share = float(np.sum(-offsets[upper[inner], 1]) / max(float(np.sum(opening)), 1e-6))
    rigid = float(np.clip(2.0 - 2.0 * share, 0.0, 1.0))
    vertices = near.vertices[near.upper]
    rim_goal = _interpolate(goal, near.parameter[near.upper])
    rim_now = _interpolate(offsets[upper], near.parameter[near.upper])
    weight = _falloff(near.distance[near.upper], contour.radius)[:, None]
    correction = np.zeros_like(points)
    correction[vertices] = weight * ((rim_goal - rim_now) + rigid * (rim_now - offsets[vertices]))
    return correction


def along(points: np.ndarray, chain: np.ndarray) -> np.ndarray:
    """Share of the way (by X) from the chain's first entry to its last, of each inner entry."""
    x = points[chain, 0]
    return (x[1:-1] - x[0]) / (x[-1] - x[0]) if abs(x[-1] - x[0]) > 1e-9 else np.full(chain.size - 2, 0.5)


def _lid_window(points: np.ndarray, contour: Contour) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(low, high, goal) of a closed lid's gap (cm) at each inner upper sample of this contour."""
    count = contour.upper.size - 2
    low, high = np.full(count, LID_GAP_MIN), np.full(count, LID_GAP_MAX)
    if contour.own_gaps is not None:
        shares, gaps = contour.own_gaps
        order = np.argsort(shares)
        own = np.interp(along(points, contour.upper), shares[order], gaps[order])
        low, high = np.minimum(low, own), np.maximum(high, own)
    return low, high, np.clip(LID_GAP_GOAL, low, high)


def _dense(target: FaceTarget, count: int) -> np.ndarray:
    full = np.zeros((count, 3))
    full[target.indices] = target.offsets
    return full


def _with_correction(target: FaceTarget, count: int, correction: np.ndarray, scale: np.ndarray | float = 1.0) -> FaceTarget:
    """``target`` plus ``scale`` × ``correction`` (dense over the first rows), inbetweens by their weight."""
    total = np.zeros((count, 3))
    total[: correction.shape[0]] = correction * (scale if np.ndim(scale) == 0 else np.asarray(scale)[:, None])
    moved = _dense(target, count) + total
    inbetweens = []
    for item in target.inbetweens:
        full = np.zeros((count, 3))
        full[target.indices] = item.offsets
        inbetweens.append((item.weight, full + item.weight * total))
    keep = np.abs(moved).max(axis=1) > DEFAULT_TOLERANCE
    for _, offsets in inbetweens:
        keep |= np.abs(offsets).max(axis=1) > DEFAULT_TOLERANCE
    indices = np.flatnonzero(keep)
    return FaceTarget(target.name, indices, moved[indices], tuple(Inbetween(w, o[indices]) for w, o in inbetweens))


def close(
    points: np.ndarray,
    targets: Sequence[FaceTarget],
    vertex_count: int,
    lips: Contour | None,
    eyes: Mapping[str, Contour],
    probe: tuple[int, int] | None = None,
    source_gaps: Mapping[str, float] | None = None,
    overlap: str = "source",
) -> tuple[tuple[FaceTarget, ...], ClosureReport]:
    """The targets with their lip and lid closure corrected (see the module docstring), and what was done.

    ``points``: the head's rest points (the first rows of the model);
    ``vertex_count``: the whole model's; ``eyes``: contours by side
    (``"Left"``, ``"Right"``); ``probe``: the (upper, lower) lip-centre
    vertices the lip gap is reported at. ``source_gaps``: each lip-closing
    shape's signed lip gap (cm) on the source's own head (the ``MBP``
    recipe under ``"MBP"``); with ``overlap="source"`` a shape may press the
    lips past each other as far as it does there (ICT-FaceKit's pressed
    MBP), with ``"none"`` it may not: the gap's window is then [0, 0.5 mm].
    """
    if overlap not in OVERLAP_POLICIES:
        raise ValueError(f"overlap must be one of {', '.join(OVERLAP_POLICIES)}, got {overlap!r}")
    source_gaps = dict(source_gaps or {})
    from ..visemes.recipes import recipes_for_channels, resolve_recipe, viseme_recipes

    count = points.shape[0]
    by_name = {target.name: target for target in targets}
    report = ClosureReport()
    names = [target.name for target in targets]

    def head_offsets(weights: Mapping[str, float]) -> np.ndarray:
        total = np.zeros((count, 3))
        for name, weight in weights.items():
            target = by_name[name]
            inside = target.indices < count
            total[target.indices[inside]] += weight * target.offsets[inside]
        return total

    def probe_gap(offsets: np.ndarray, contour: Contour) -> float:
        if contour.probe is not None:
            upper, lower = contour.probe
        elif probe is not None and contour is lips:
            upper, lower = probe
        else:
            middle = contour.upper.size // 2
            upper, lower = contour.upper[middle], contour.lower[middle]
        return 10.0 * float(points[upper, 1] + offsets[upper, 1] - points[lower, 1] - offsets[lower, 1])

    def correct(label: str, weights: Mapping[str, float], carriers: Mapping[str, float], contour: Contour, kind: str, shape: str) -> None:
        near = _field(points, contour)
        offsets = head_offsets(weights)
        low = LIP_GAP_MIN
        if kind == "lips" and overlap == "source" and shape in source_gaps:
            low = min(LIP_GAP_MIN, source_gaps[shape])
        before, range_before = probe_gap(offsets, contour), _range(_gaps(points + offsets, contour))
        total = np.zeros((count, 3))
        for _ in range(PASSES):
            if kind == "lips":
                step = _lip_correction(points, offsets + total, contour, near, low)
            else:
                step = _lid_correction(points, offsets + total, contour, near)
            if not np.abs(step).max() > 1e-7:
                break
            total += step
        after, range_after = probe_gap(offsets + total, contour), _range(_gaps(points + offsets + total, contour))
        report.shapes[label] = {"what": "lip" if kind == "lips" else "lid", "before": before, "after": after,
                                "low_before": range_before[0], "high_before": range_before[1],
                                "low_after": range_after[0], "high_after": range_after[1],
                                "corrected": bool(np.abs(total).max() > 1e-7)}
        if not report.shapes[label]["corrected"]:
            return
        # Shared between the carrying shapes as each moves the vertex (evenly where none moves it).
        moves = np.stack([np.linalg.norm(head_offsets({name: 1.0}), axis=1) * abs(weight) for name, weight in carriers.items()])
        totals = moves.sum(axis=0)
        shares = np.where(totals > 1e-9, moves / np.maximum(totals, 1e-9), 1.0 / len(carriers))
        for (name, weight), share in zip(carriers.items(), shares):
            by_name[name] = _with_correction(by_name[name], vertex_count, total, share / weight)

    if lips is not None:
        shared = bool(np.all(np.isin(lips.upper[1:-1], lips.lower)))
        closing = lip_closing_shapes(names)
        if shared:
            for name in closing or ["MBP"]:
                report.shapes[name] = {"note": "lips are one surface (no inner mouth): not corrected, they stretch"}
        else:
            for name in closing:
                correct(name, {name: 1.0}, {name: 1.0}, lips, "lips", name)
            mbp = "MBP"
            if mbp not in by_name:
                recipe = resolve_recipe(viseme_recipes()[mbp], names)
                if recipe:
                    others = recipes_for_channels(names)
                    used = {channel for viseme, weights in others.items() if viseme != mbp for channel in weights}
                    carriers = {c: w for c, w in recipe.items() if c not in used and w > 0} or dict([max(recipe.items(), key=lambda kv: kv[1])])
                    strongest = max(carriers.values())
                    carriers = {c: w for c, w in carriers.items() if w >= 0.5 * strongest}
                    correct(f"{mbp} (recipe)", recipe, carriers, lips, "lips", mbp)
    for name, sides in blink_shapes(names).items():
        for side in sides:
            if side in eyes:
                correct(name if len(sides) == 1 else f"{name} {side}", {name: 1.0}, {name: 1.0}, eyes[side], "lids", name)
    for entry in report.shapes.values():
        if "note" not in entry:
            log.info("adapt closure: %s gap %.2f -> %.2f mm", entry["what"], entry["before"], entry["after"])
    return tuple(by_name[target.name] for target in targets), report


def _range(gaps: np.ndarray) -> tuple[float, float]:
    """(smallest, largest) gap along a contour, mm."""
    return (10.0 * float(gaps.min()), 10.0 * float(gaps.max())) if gaps.size else (0.0, 0.0)
