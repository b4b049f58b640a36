"""Importing the ICT-FaceKit face model (``FaceXModel/`` folder, MIT licence) as a face model.

The generic model is ``generic_neutral_mesh.obj`` split into parts by the
vertex ranges of ``data/ict_parts.toml`` (the ICT-FaceKit README's
tables), with the 53 ARKit-named expression OBJs listed in
``vertex_indices.json`` as sparse targets (eq. 7.1). A specific head is
an identity OBJ, or the neutral plus a PCA combination
Σ c_k·(identity_k − neutral); its targets are the generic offsets (eq. 7.3).
Visemes and expressions can be added as BlendShapes of their own, built
from the ARKit recipes (:mod:`usdface.visemes.recipes`).

Parsed data is cached as npz in the user cache folder
(:func:`usdface.cache.cache_dir`), keyed by the source files' names,
sizes and modification times.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..cache import files_key, load_entry, store_entry
from ..errors import FaceModelError, InputFileError, TopologyMismatchError
from ..visemes.recipes import expression_recipes, resolve_recipe, viseme_recipes
from .model import FaceModel, FacePart, FaceTarget, PartLook
from .obj import face_section, read_obj, read_obj_points
from .transfer import DEFAULT_TOLERANCE, sparse_offsets, specialise

log = logging.getLogger(__name__)

NEUTRAL_FILE = "generic_neutral_mesh.obj"
INDEX_FILE = "vertex_indices.json"
CACHE_VERSION = "1"
VISEME_MODES = ("arkit", "blendshapes")


@functools.cache
def ict_layout() -> dict:
    """The part split, landmarks and regions of ``data/ict_parts.toml``."""
    return tomllib.loads((resources.files("usdface.face") / "data" / "ict_parts.toml").read_text(encoding="utf-8"))


def _sources(directory: Path) -> tuple[list[str], list[Path], list[Path]]:
    """(expression names, expression files, identity files) of a FaceXModel folder."""
    if not directory.is_dir():
        raise InputFileError(f"no ICT-FaceKit FaceXModel folder at {directory}")
    for name in (NEUTRAL_FILE, INDEX_FILE):
        if not (directory / name).is_file():
            raise InputFileError(f"{directory} is not an ICT-FaceKit FaceXModel folder: {name} is missing")
    try:
        expressions = [str(name) for name in _index_table(directory)["expressions"]]
    except (KeyError, TypeError) as exc:
        raise InputFileError(f"{directory / INDEX_FILE} has no 'expressions' list") from exc
    files = [directory / f"{name}.obj" for name in expressions]
    missing = [file.name for file in files if not file.is_file()]
    if missing:
        raise InputFileError(f"{directory} lacks expression OBJs: {', '.join(missing[:5])}")
    identities = sorted(directory.glob("identity[0-9][0-9][0-9].obj"))
    return expressions, files, identities


def _index_table(directory: Path) -> dict:
    try:
        table = json.loads((directory / INDEX_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputFileError(f"cannot read {directory / INDEX_FILE}: {exc}") from exc
    if not isinstance(table, dict):
        raise InputFileError(f"{directory / INDEX_FILE} is not a JSON object")
    return table


def load_ict_arrays(directory: str | os.PathLike[str], use_cache: bool = True) -> dict[str, np.ndarray]:
    """The parsed generic model arrays of a FaceXModel folder, from the cache when it is current."""
    directory = Path(directory)
    expressions, files, identities = _sources(directory)
    key = files_key("ict", [directory / INDEX_FILE, directory / NEUTRAL_FILE, *files, *identities], CACHE_VERSION)
    if use_cache:
        cached = load_entry(key)
        if cached is not None:
            log.info("ICT-FaceKit model from cache %s", key)
            return cached
    started = time.perf_counter()
    arrays = _parse(directory, expressions, files, identities)
    log.info("parsed ICT-FaceKit model in %.2f s", time.perf_counter() - started)
    if use_cache:
        store_entry(key, arrays)
    return arrays


def _parse(directory: Path, expressions: list[str], files: list[Path], identities: list[Path]) -> dict[str, np.ndarray]:
    mesh = read_obj(directory / NEUTRAL_FILE)
    count = mesh.points.shape[0]
    topology = face_section(directory / NEUTRAL_FILE)
    arrays: dict[str, np.ndarray] = {
        "points": mesh.points,
        "counts": mesh.face_vertex_counts,
        "indices": mesh.face_vertex_indices,
        "uvs": mesh.uvs if mesh.uvs is not None else np.zeros((0, 2)),
        "uv_indices": mesh.uv_indices if mesh.uv_indices is not None else np.zeros(0, dtype=np.int64),
        "expressions": np.array(expressions),
        "multi_pie_68": np.asarray(_index_table(directory).get("idx_to_landmark_verts", []), dtype=np.int64),
    }
    for name, file in zip(expressions, files):
        _check_same_faces(file, topology)
        moved, offsets = sparse_offsets(mesh.points, read_obj_points(file, count), DEFAULT_TOLERANCE)
        arrays[f"target:{name}:indices"] = moved
        arrays[f"target:{name}:offsets"] = offsets.astype(np.float32)
    shapes = [read_obj_points(file, count) for file in identities]
    for file in identities:
        _check_same_faces(file, topology)
    arrays["identities"] = np.stack(shapes).astype(np.float64) if shapes else np.zeros((0, count, 3))
    return arrays


def _check_same_faces(file: Path, topology: bytes) -> None:
    if face_section(file) != topology:
        raise TopologyMismatchError(f"{file} does not share the faces of {NEUTRAL_FILE}")


def import_ict(
    directory: str | os.PathLike[str],
    identity: int | None = None,
    pca: Sequence[float] | None = None,
    visemes: str = "arkit",
    use_cache: bool = True,
) -> FaceModel:
    """An ICT-FaceKit face model: the generic head, or a specific one by ``identity`` or ``pca``.

    ``identity`` picks ``identityKKK.obj`` as the specific neutral; ``pca``
    gives coefficients c_1.. for neutral + Σ c_k (identity_k − neutral).
    ``visemes="blendshapes"`` adds the 16 fd16 visemes and the expression
    shapes (blink, browRaise, smileClosed) as targets built from the ARKit
    recipes; ``"arkit"`` keeps only the 53 ARKit-named shapes.
    """
    if visemes not in VISEME_MODES:
        raise FaceModelError(f"visemes must be one of {', '.join(VISEME_MODES)}, got {visemes!r}")
    if identity is not None and pca is not None:
        raise FaceModelError("give either an identity or PCA coefficients, not both")
    arrays = load_ict_arrays(directory, use_cache=use_cache)
    generic = _generic_model(arrays)
    split = part_split(arrays["counts"], arrays["indices"], arrays["points"].shape[0], arrays["points"])
    if visemes == "blendshapes":
        generic = generic.with_changes(targets=generic.targets + _recipe_targets(generic))
    identities = arrays["identities"]
    if identity is not None:
        if not isinstance(identity, (int, np.integer)) or not 0 <= identity < identities.shape[0]:
            raise FaceModelError(f"identity must be 0..{identities.shape[0] - 1} for {directory}, got {identity!r}")
        return _specific(generic, split.expand(identities[identity]), f"ict_identity{identity:03d}", {"identity": str(identity)})
    if pca is not None:
        coefficients = np.asarray(list(pca), dtype=np.float64)
        if coefficients.ndim != 1 or coefficients.size == 0 or not np.isfinite(coefficients).all():
            raise FaceModelError(f"PCA coefficients must be finite numbers, got {list(pca)!r}")
        if coefficients.size > identities.shape[0]:
            raise FaceModelError(f"{coefficients.size} PCA coefficients but {directory} has {identities.shape[0]} identity shapes")
        modes = identities[: coefficients.size] - arrays["points"]
        points = split.expand(arrays["points"] + np.tensordot(coefficients, modes, axes=1))
        return _specific(generic, points, "ict_pca", {"pca": ",".join(f"{c:g}" for c in coefficients)})
    return generic


def _specific(generic: FaceModel, points: np.ndarray, name: str, metadata: dict[str, str]) -> FaceModel:
    face = specialise(generic, points, name=name)
    return face.with_changes(metadata={**face.metadata, **metadata})


def _generic_model(arrays: dict[str, np.ndarray]) -> FaceModel:
    layout = ict_layout()
    count = arrays["points"].shape[0]
    if count != int(layout["vertex_count"]):
        raise FaceModelError(f"the neutral has {count} vertices, an ICT-FaceKit FaceXModel has {layout['vertex_count']}")
    split = part_split(arrays["counts"], arrays["indices"], count, arrays["points"])
    points = arrays["points"][split.source]
    parts = tuple(
        FacePart(
            entry["name"],
            entry["kind"],
            split.part_vertices[number],
            PartLook(tuple(entry["diffuse"]), float(entry.get("roughness", 0.5)), float(entry.get("opacity", 1.0)), float(entry.get("clearcoat", 0.0))),
        )
        for number, entry in enumerate(layout["parts"])
    )
    targets = tuple(
        split.target(str(name), arrays[f"target:{name}:indices"], arrays[f"target:{name}:offsets"].astype(np.float64))
        for name in arrays["expressions"]
    )
    regions = {name: np.concatenate([np.arange(a, b) for a, b in ranges]) for name, ranges in layout["regions"].items()}
    uvs = uv_indices = None
    if arrays["uvs"].size:
        # The OBJ repeats some texture coordinates; store each distinct one once.
        uvs, first = np.unique(arrays["uvs"], axis=0, return_inverse=True)
        uv_indices = first.reshape(-1)[arrays["uv_indices"]]
    return FaceModel(
        "ict_generic",
        points,
        arrays["counts"],
        split.indices,
        parts=parts,
        targets=targets,
        uvs=uvs,
        uv_indices=uv_indices,
        landmarks=_landmarks(arrays),
        regions=regions,
        metadata={"source": "ICT-FaceKit FaceXModel (MIT licence, USC Institute for Creative Technologies)"},
    )


@dataclass(frozen=True, eq=False)
class PartSplit:
    """ICT vertices with the copies that let each part own all the vertices of its polygons.

    Vertex k < 26,719 is the OBJ's vertex k; copies follow, ``source``
    naming the OBJ vertex each model vertex comes from.
    """

    source: np.ndarray
    indices: np.ndarray
    part_vertices: tuple[np.ndarray, ...]

    def expand(self, points: np.ndarray) -> np.ndarray:
        """Per-OBJ-vertex data (e.g. an identity's points) for the model's vertices."""
        return points[self.source]

    def target(self, name: str, indices: np.ndarray, offsets: np.ndarray) -> FaceTarget:
        """A target over OBJ vertices, with the copies of moved vertices moving alike."""
        dense = np.zeros((int(self.source.max()) + 1, 3))
        dense[indices] = offsets
        moved = np.zeros(dense.shape[0], dtype=bool)
        moved[indices] = True
        model_moved = np.flatnonzero(moved[self.source])
        return FaceTarget(name, model_moved, dense[self.source[model_moved]])


def part_split(counts: np.ndarray, indices: np.ndarray, count: int, points: np.ndarray | None = None) -> PartSplit:
    """Assign polygons to parts by the layout's polygon ranges and copy vertices they borrow.

    A part with a ``cap`` (``{ of = PART, degrees = D }``) takes the
    polygons of PART's ranges whose centre lies within D degrees of the
    eye's forward axis (+Z), seen from the centre of the sphere fitted to
    each of PART's polygon ranges (one per eye); caps are taken in layout
    order, so a narrower one listed later takes the middle of a wider one.
    That needs the neutral ``points``.
    """
    layout = ict_layout()
    vertex_owner = np.full(count, -1, dtype=np.int64)
    face_owner = np.full(counts.size, -1, dtype=np.int64)
    for number, entry in enumerate(layout["parts"]):
        for start, stop in entry["ranges"]:
            vertex_owner[start:stop] = number
        for start, stop in entry["faces"]:
            face_owner[start:stop] = number
    if (vertex_owner < 0).any() or (face_owner < 0).any():
        raise FaceModelError("ict_parts.toml leaves vertices or polygons without a part")
    if any("cap" in entry for entry in layout["parts"]):
        if points is None:
            raise FaceModelError("splitting the ICT-FaceKit eyes needs the neutral points")
        _take_caps(layout["parts"], counts, indices, points, vertex_owner, face_owner)
    corner_part = np.repeat(face_owner, counts)
    borrowed = vertex_owner[indices] != corner_part
    pairs = np.unique(np.stack([indices[borrowed], corner_part[borrowed]], axis=1), axis=0)
    copies = count + np.arange(pairs.shape[0])
    lookup = {(int(v), int(p)): int(c) for (v, p), c in zip(pairs, copies)}
    new_indices = indices.copy()
    for position in np.flatnonzero(borrowed):
        new_indices[position] = lookup[(int(indices[position]), int(corner_part[position]))]
    source = np.concatenate([np.arange(count), pairs[:, 0]]) if pairs.size else np.arange(count)
    owner = np.concatenate([vertex_owner, pairs[:, 1]]) if pairs.size else vertex_owner
    part_vertices = tuple(np.flatnonzero(owner == number) for number in range(len(layout["parts"])))
    return PartSplit(source, new_indices, part_vertices)


def _take_caps(parts: list[dict], counts: np.ndarray, indices: np.ndarray, points: np.ndarray, vertex_owner: np.ndarray, face_owner: np.ndarray) -> None:
    """Give each cap part its polygons (and the vertices only they use), in place; see :func:`part_split`."""
    names = [entry["name"] for entry in parts]
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    centres = np.add.reduceat(points[indices], starts) / counts[:, None]
    for number, entry in enumerate(parts):
        if "cap" not in entry:
            continue
        source = names.index(entry["cap"]["of"])
        cosine = np.cos(np.radians(float(entry["cap"]["degrees"])))
        for start, stop in parts[source]["faces"]:
            faces = np.arange(start, stop)
            used = np.unique(indices[np.concatenate([np.arange(starts[f], starts[f] + counts[f]) for f in faces])])
            centre = _sphere_centre(points[used])
            toward = centres[faces] - centre
            inside = toward[:, 2] > cosine * np.linalg.norm(toward, axis=1)
            # A later, narrower cap of the same part takes its middle.
            face_owner[faces] = _without_bowties(faces, face_owner[faces], inside, number, starts, counts, indices)
    # A vertex no polygon of its own part uses any more goes to a part that uses it.
    corner_part = np.repeat(face_owner, counts)
    parts_count = len(parts)
    in_use = np.isin(np.arange(vertex_owner.size) * parts_count + vertex_owner, indices * parts_count + corner_part)
    user = np.full(vertex_owner.size, -1, dtype=np.int64)
    user[indices] = corner_part
    vertex_owner[~in_use & (user >= 0)] = user[~in_use & (user >= 0)]


def _without_bowties(
    faces: np.ndarray, owners: np.ndarray, inside: np.ndarray, number: int, starts: np.ndarray, counts: np.ndarray, indices: np.ndarray
) -> np.ndarray:
    """The owners of ``faces`` once part ``number`` takes those ``inside``, grown so no part meets itself at a lone corner.

    Two polygons of one part that share only a vertex would make it a
    non-manifold vertex of that part's mesh; such a vertex's polygons all
    join the cap.
    """
    corners = [indices[starts[face] : starts[face] + counts[face]].tolist() for face in faces]
    around: dict[int, list[int]] = {}
    for position, corner in enumerate(corners):
        for vertex in corner:
            around.setdefault(vertex, []).append(position)
    inside = inside.copy()
    while True:
        result = np.where(inside, number, owners)
        pinched = [
            vertex for vertex, users in around.items()
            if any(_fans(vertex, [u for u in users if result[u] == part], corners) > 1 for part in set(result[users].tolist()))
        ]
        if not pinched:
            return result
        for vertex in pinched:
            inside[around[vertex]] = True


def _fans(vertex: int, users: list[int], corners: list[list[int]]) -> int:
    """How many edge-connected groups the polygons ``users`` form around ``vertex``."""
    group = {user: user for user in users}

    def root(user: int) -> int:
        while group[user] != user:
            user = group[user]
        return user

    by_edge: dict[int, int] = {}
    for user in users:
        corner = corners[user]
        at = corner.index(vertex)
        for neighbour in (corner[at - 1], corner[(at + 1) % len(corner)]):
            if neighbour in by_edge:
                group[root(user)] = root(by_edge[neighbour])
            else:
                by_edge[neighbour] = user
    return len({root(user) for user in users})


def _sphere_centre(points: np.ndarray) -> np.ndarray:
    """The centre of the least-squares sphere through ``points``."""
    system = np.c_[2.0 * points, np.ones(points.shape[0])]
    solution = np.linalg.lstsq(system, (points**2).sum(axis=1), rcond=None)[0]
    return solution[:3]


def _landmarks(arrays: dict[str, np.ndarray]) -> dict[str, int]:
    """Landmarks from the Multi-PIE 68 numbering (the ICT README's index list)."""
    multi_pie = arrays["multi_pie_68"]
    if multi_pie.size != 68:
        raise FaceModelError(f"{INDEX_FILE} lists {multi_pie.size} landmark vertices, expected the 68 Multi-PIE ones")
    return {name: int(multi_pie[number]) for name, number in ict_layout()["landmarks"].items()}


def _recipe_targets(generic: FaceModel) -> tuple[FaceTarget, ...]:
    """fd16 visemes and expression shapes as weighted sums of the ARKit targets."""
    channels = generic.target_names
    targets = []
    for name, recipe in {**viseme_recipes(), **expression_recipes()}.items():
        weights = resolve_recipe(recipe, channels)
        dense = np.zeros_like(generic.points)
        for channel, weight in weights.items():
            shape = generic.target(channel)
            dense[shape.indices] += weight * shape.offsets
        moved = np.flatnonzero(np.abs(dense).max(axis=1) > 0)
        targets.append(FaceTarget(name, moved, dense[moved]))
    return tuple(targets)
