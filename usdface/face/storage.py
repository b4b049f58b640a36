"""A :class:`~usdface.face.model.FaceModel` as plain named arrays (for npz cache entries) and back.

>>> import numpy as np
>>> from usdface.face.model import FaceModel, FacePart, FaceTarget
>>> model = FaceModel("tri", np.eye(3), [3], [0, 1, 2], parts=(FacePart("Skin", "skin", np.arange(3)),),
...                   targets=(FaceTarget("up", [1], [[0, 1.0, 0]]),), landmarks={"tip": 2})
>>> copy = model_from_arrays(model_to_arrays(model))
>>> copy.target_names, copy.landmarks["tip"], np.array_equal(copy.points, model.points)
(('up',), 2, True)
"""

from __future__ import annotations

import numpy as np

from .model import FaceModel, FacePart, FaceTarget, Inbetween, PartLook


def model_to_arrays(model: FaceModel) -> dict[str, np.ndarray]:
    """Every field of ``model`` as arrays with string keys."""
    arrays: dict[str, np.ndarray] = {
        "name": np.array(model.name),
        "points": model.points,
        "counts": model.face_vertex_counts,
        "indices": model.face_vertex_indices,
        "part_names": np.array([part.name for part in model.parts]),
        "part_kinds": np.array([part.kind for part in model.parts]),
        "part_looks": np.array([[*part.look.diffuse, part.look.roughness, part.look.opacity, part.look.clearcoat] for part in model.parts]),
        "target_names": np.array(list(model.target_names) or [""])[: len(model.targets)],
        "landmark_names": np.array(list(model.landmarks) or [""])[: len(model.landmarks)],
        "landmark_indices": np.array(list(model.landmarks.values()), dtype=np.int64),
        "region_names": np.array(list(model.regions) or [""])[: len(model.regions)],
        "metadata": np.array([[key, value] for key, value in model.metadata.items()] or [["", ""]])[: len(model.metadata)],
    }
    for optional in ("uvs", "uv_indices", "normals"):
        if getattr(model, optional) is not None:
            arrays[optional] = getattr(model, optional)
    for part in model.parts:
        arrays[f"part:{part.name}"] = part.vertices
    for name, vertices in model.regions.items():
        arrays[f"region:{name}"] = vertices
    for target in model.targets:
        arrays[f"target:{target.name}:indices"] = target.indices
        arrays[f"target:{target.name}:offsets"] = target.offsets
        arrays[f"target:{target.name}:inbetween_weights"] = np.array([b.weight for b in target.inbetweens], dtype=np.float64)
        arrays[f"target:{target.name}:inbetween_offsets"] = (
            np.stack([b.offsets for b in target.inbetweens]) if target.inbetweens else np.zeros((0, target.indices.size, 3))
        )
    return arrays


def model_from_arrays(arrays: dict[str, np.ndarray]) -> FaceModel:
    """The face model :func:`model_to_arrays` stored (validated again)."""
    parts = tuple(
        FacePart(str(name), str(kind), arrays[f"part:{name}"], PartLook((float(look[0]), float(look[1]), float(look[2])), float(look[3]), float(look[4]), float(look[5])))
        for name, kind, look in zip(arrays["part_names"], arrays["part_kinds"], arrays["part_looks"])
    )
    targets = tuple(
        FaceTarget(
            str(name),
            arrays[f"target:{name}:indices"],
            arrays[f"target:{name}:offsets"],
            tuple(Inbetween(float(w), offsets) for w, offsets in zip(arrays[f"target:{name}:inbetween_weights"], arrays[f"target:{name}:inbetween_offsets"])),
        )
        for name in arrays["target_names"]
    )
    return FaceModel(
        str(arrays["name"]),
        arrays["points"],
        arrays["counts"],
        arrays["indices"],
        parts=parts,
        targets=targets,
        uvs=arrays.get("uvs"),
        uv_indices=arrays.get("uv_indices"),
        normals=arrays.get("normals"),
        landmarks={str(k): int(v) for k, v in zip(arrays["landmark_names"], arrays["landmark_indices"])},
        regions={str(name): arrays[f"region:{name}"] for name in arrays["region_names"]},
        metadata={str(k): str(v) for k, v in arrays["metadata"]},
    )
