"""Generic → specific targets: the thesis's vertex-offset transfer (eq. 7.1–7.3).

Targets are defined once on a generic model. For the generic neutral
V_G,N and a posed generic V_G,p the offsets are (eq. 7.1)::

    O_p[i] = V_G,p[i] − V_G,N[i]

and a specific head of the same topology with neutral V_s,N gets (eq. 7.3)::

    V_s,p[i] = V_s,N[i] + O_p[i] · M        (M = 1 gives eq. 7.2)

which is what a UsdSkel BlendShape with offsets O_p · M does at weight 1.
Offsets are kept sparse: only vertices that move more than a tolerance.

The thesis: Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis, DigiPen Institute of Technology, 2008.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import FaceModelError, TopologyMismatchError
from .model import FaceModel, FaceTarget, Inbetween

#: Offsets shorter than this (model units, cm) are dropped from sparse targets.
DEFAULT_TOLERANCE = 1e-5


def sparse_offsets(neutral: np.ndarray, posed: np.ndarray, tolerance: float = DEFAULT_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 7.1 kept sparse: (indices, offsets) of the vertices that move more than ``tolerance``.

    >>> import numpy as np
    >>> neutral = np.zeros((3, 3)); posed = neutral.copy(); posed[1, 2] = 0.5
    >>> indices, offsets = sparse_offsets(neutral, posed)
    >>> indices.tolist(), offsets.tolist()
    ([1], [[0.0, 0.0, 0.5]])
    """
    neutral = np.asarray(neutral, dtype=np.float64)
    posed = np.asarray(posed, dtype=np.float64)
    if neutral.shape != posed.shape or neutral.ndim != 2 or neutral.shape[1] != 3:
        raise TopologyMismatchError(f"posed points {posed.shape} do not match the neutral {neutral.shape}")
    offsets = posed - neutral
    moved = np.flatnonzero(np.einsum("ij,ij->i", offsets, offsets) > tolerance * tolerance)
    return moved, offsets[moved]


def target_from_shapes(
    name: str,
    neutral: np.ndarray,
    posed: np.ndarray,
    inbetweens: Mapping[float, np.ndarray] | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> FaceTarget:
    """A sparse target from dense generic shapes: the posed points (and inbetween points by weight)."""
    indices, offsets = sparse_offsets(neutral, posed, tolerance)
    extra = []
    if inbetweens:
        moved = [indices] + [sparse_offsets(neutral, shape, tolerance)[0] for shape in inbetweens.values()]
        indices = np.unique(np.concatenate(moved))
        offsets = (np.asarray(posed, dtype=np.float64) - neutral)[indices]
        extra = [Inbetween(float(w), (np.asarray(shape, dtype=np.float64) - neutral)[indices]) for w, shape in inbetweens.items()]
    return FaceTarget(name, indices, offsets, tuple(extra))


def check_same_topology(generic: FaceModel, specific: FaceModel) -> None:
    """Raise :class:`TopologyMismatchError` unless both have the same vertex count and face-vertex indices."""
    if generic.vertex_count != specific.vertex_count:
        raise TopologyMismatchError(
            f"{specific.name} has {specific.vertex_count} vertices but {generic.name} has {generic.vertex_count}: "
            "eq. 7.2 needs models of equal vertex count and indexing"
        )
    same_counts = np.array_equal(generic.face_vertex_counts, specific.face_vertex_counts)
    if not same_counts or not np.array_equal(generic.face_vertex_indices, specific.face_vertex_indices):
        if not same_counts:
            detail = f"{specific.face_vertex_counts.size} faces vs {generic.face_vertex_counts.size}"
        else:
            corner = int(np.argmax(generic.face_vertex_indices != specific.face_vertex_indices))
            detail = f"face-vertex index {corner} differs"
        raise TopologyMismatchError(f"{specific.name} and {generic.name} have different topology ({detail})")


def modifiers_for(targets: tuple[FaceTarget, ...], modifier: float = 1.0, per_target: Mapping[str, float] | None = None) -> dict[str, float]:
    """The articulation modifier M of each target: ``per_target[name]`` where given, else ``modifier``."""
    per_target = dict(per_target or {})
    names = {target.name for target in targets}
    unknown = sorted(set(per_target) - names)
    if unknown:
        raise FaceModelError(f"modifiers given for unknown targets: {', '.join(unknown)}")
    values = {target.name: float(per_target.get(target.name, modifier)) for target in targets}
    bad = [name for name, value in values.items() if not np.isfinite(value)]
    if bad:
        raise FaceModelError(f"modifier of {bad[0]} is not finite")
    return values


def specialise(
    generic: FaceModel,
    specific: FaceModel | np.ndarray,
    modifier: float = 1.0,
    per_target: Mapping[str, float] | None = None,
    name: str | None = None,
) -> FaceModel:
    """Eq. 7.3: the generic model's targets on a specific neutral, offsets scaled by M.

    ``specific`` is a face model of the same topology (its own targets are
    ignored) or just its (n, 3) neutral points. Parts, UVs, landmarks and
    regions come from the generic model; normals are dropped when the
    neutral changes (recompute them for the new shape).
    """
    if isinstance(specific, FaceModel):
        check_same_topology(generic, specific)
        points = specific.points
        label = name or specific.name
    else:
        points = np.asarray(specific, dtype=np.float64)
        if points.shape != generic.points.shape:
            raise TopologyMismatchError(f"specific neutral has shape {points.shape}, the generic model {generic.points.shape}")
        label = name or f"{generic.name}_specific"
    values = modifiers_for(generic.targets, modifier, per_target)
    targets = tuple(target if values[target.name] == 1.0 else target.scaled(values[target.name]) for target in generic.targets)
    metadata = dict(generic.metadata)
    metadata["generic"] = generic.name
    return generic.with_changes(name=label, points=points, targets=targets, normals=None, metadata=metadata)


def scale_targets(model: FaceModel, modifier: float = 1.0, per_target: Mapping[str, float] | None = None) -> FaceModel:
    """The model with each target's offsets multiplied by its modifier M."""
    values = modifiers_for(model.targets, modifier, per_target)
    if all(value == 1.0 for value in values.values()):
        return model
    return model.with_changes(targets=tuple(target.scaled(values[target.name]) for target in model.targets))
