"""Face model data, validation and the generic -> specific transfer (eq. 7.1-7.3)."""

from __future__ import annotations

import numpy as np
import pytest

from usdface.errors import FaceModelError, TopologyMismatchError, UsdFaceError
from usdface.face.model import FaceModel, FacePart, FaceTarget, Inbetween, triangulate, vertex_normals
from usdface.face.transfer import check_same_topology, sparse_offsets, specialise, target_from_shapes


def grid_model(name: str = "grid", size: int = 5, targets: tuple = ()) -> FaceModel:
    """Two 5x5 quad grids: a 'skin' part and a 'teeth' part."""
    xs, ys = np.meshgrid(np.arange(size, dtype=float), np.arange(size, dtype=float))
    sheet = np.stack([xs.ravel(), ys.ravel(), np.zeros(size * size)], axis=1)
    points = np.concatenate([sheet, sheet + [0.0, 0.0, -1.0]])
    quads = np.array([[j * size + i, j * size + i + 1, (j + 1) * size + i + 1, (j + 1) * size + i] for j in range(size - 1) for i in range(size - 1)])
    faces = np.concatenate([quads, quads + size * size])
    n = size * size
    return FaceModel(
        name, points, np.full(len(faces), 4), faces.ravel(),
        parts=(FacePart("Skin", "skin", np.arange(n)), FacePart("Teeth", "teeth", np.arange(n, 2 * n))),
        targets=targets,
        landmarks={"upperLipCentre": 7, "lowerLipCentre": 2},
    )


def test_valid_model_queries():
    target = FaceTarget("jawOpen", [3, 30], [[0, -1, 0], [0, -2, 0]])
    model = grid_model(targets=(target,))
    assert model.vertex_count == 50
    assert model.target_names == ("jawOpen",)
    assert model.part_faces("Teeth").tolist() == list(range(16, 32))
    moved = model.target_points("jawOpen")
    assert moved[30, 1] == model.points[30, 1] - 2
    assert np.array_equal(np.delete(moved, [3, 30], axis=0), np.delete(model.points, [3, 30], axis=0))
    assert model.lip_gap(model.points) == pytest.approx(1.0)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"points": np.full((50, 3), np.nan)}, "NaN"),
        ({"points": np.zeros((50, 2))}, "(n, 3)"),
        ({"face_vertex_counts": np.full(32, 3)}, "sum to"),
        ({"face_vertex_indices": np.full(128, 99)}, "outside"),
        ({"face_vertex_indices": np.tile([0, 0, 1, 2], 32)}, "degenerate"),
        ({"parts": (FacePart("Skin", "skin", np.arange(25)),)}, "belong to no part"),
        ({"parts": (FacePart("Skin", "skin", np.arange(30)), FacePart("Teeth", "teeth", np.arange(30, 50)))}, "spans two parts"),
        ({"targets": (FaceTarget("a", np.array([1]), np.array([[0, 0, 1]])), FaceTarget("a", np.array([2]), np.array([[0, 0, 1]])))}, "two targets named a"),
        ({"targets": (FaceTarget("a", np.array([80]), np.array([[0, 0, 1]])),)}, "outside"),
        ({"landmarks": {"upperLipCentre": 500}}, "landmark"),
        ({"uvs": np.zeros((3, 2))}, "per-vertex uvs"),
    ],
)
def test_invalid_models_raise_clear_errors(change, message):
    with pytest.raises(FaceModelError, match=message):
        grid_model().with_changes(**change)


def test_invalid_parts_and_targets():
    with pytest.raises(FaceModelError, match="kind"):
        FacePart("Skin", "hair", np.arange(3))
    with pytest.raises(FaceModelError, match="identifier"):
        FacePart("my skin", "skin", np.arange(3))
    with pytest.raises(FaceModelError, match="offsets must be"):
        FaceTarget("x", [1, 2], [[0, 0, 1]])
    with pytest.raises(FaceModelError, match="repeated"):
        FaceTarget("x", [1, 1], [[0, 0, 1], [0, 0, 1]])
    with pytest.raises(FaceModelError, match="not 0 or 1"):
        FaceTarget("x", [1], [[0, 0, 1]], (Inbetween(1.0, [[0, 0, 0.5]]),))
    assert issubclass(FaceModelError, UsdFaceError)


def test_inbetweens_follow_usdskel_piecewise_rule():
    target = FaceTarget("blink", [0], [[0.0, 0.0, 1.0]], (Inbetween(0.5, [[0.0, 0.0, 0.8]]),))
    assert target.offsets_at(0.25)[0, 2] == pytest.approx(0.4)
    assert target.offsets_at(0.5)[0, 2] == pytest.approx(0.8)
    assert target.offsets_at(0.75)[0, 2] == pytest.approx(0.9)
    assert target.offsets_at(1.5)[0, 2] == pytest.approx(1.2)  # extrapolated from the last two shapes
    assert target.offsets_at(-0.5)[0, 2] == pytest.approx(-0.8)


def test_sparse_offsets_keep_only_moving_vertices():
    neutral = np.zeros((100, 3))
    posed = neutral.copy()
    posed[[4, 50], 1] = [0.5, -0.25]
    posed[60, 0] = 1e-7  # below the tolerance
    indices, offsets = sparse_offsets(neutral, posed)
    assert indices.tolist() == [4, 50]
    assert offsets[:, 1].tolist() == [0.5, -0.25]
    target = target_from_shapes("t", neutral, posed, inbetweens={0.5: neutral + [0, 0, 0.1]})
    assert target.indices.size == 100  # an inbetween that moves everything widens the set
    assert target.inbetweens[0].weight == 0.5


def test_transfer_equation_on_a_specific_head():
    """V_s,p = V_s,N + (V_G,p - V_G,N) * M, globally and per target."""
    rng = np.random.default_rng(3)
    generic = grid_model("generic")
    posed = {name: generic.points + rng.normal(scale=0.1, size=generic.points.shape) * (rng.random((50, 1)) > 0.5) for name in ("AA", "MBP")}
    generic = generic.with_changes(targets=tuple(target_from_shapes(name, generic.points, shape) for name, shape in posed.items()))
    specific_points = generic.points * [1.2, 0.9, 1.0] + [0.0, 0.5, 0.3]
    specific = grid_model("specific").with_changes(points=specific_points)
    face = specialise(generic, specific, modifier=0.7, per_target={"MBP": 1.3})
    assert face.name == "specific"
    for name, modifier in (("AA", 0.7), ("MBP", 1.3)):
        expected = specific_points + (posed[name] - generic.points) * modifier
        assert np.allclose(face.target_points(name), expected, atol=1e-9)
    assert np.array_equal(face.target("AA").indices, generic.target("AA").indices)  # sparse pattern carried over


def test_topology_mismatch_is_reported():
    generic = grid_model("generic")
    with pytest.raises(TopologyMismatchError, match="vertices"):
        check_same_topology(generic, grid_model("small", size=4))
    rewired = generic.with_changes(name="rewired", face_vertex_indices=np.roll(generic.face_vertex_indices.reshape(-1, 4), 1, axis=1).ravel())
    with pytest.raises(TopologyMismatchError, match="different topology"):
        specialise(generic, rewired)
    with pytest.raises(TopologyMismatchError):
        specialise(generic, np.zeros((10, 3)))
    with pytest.raises(FaceModelError, match="unknown targets"):
        specialise(generic, generic, per_target={"nope": 1.0})


def test_triangulate_and_normals():
    triangles = triangulate(np.array([4, 3]), np.array([0, 1, 2, 3, 1, 4, 2]))
    assert triangles.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0.0]])
    normals = vertex_normals(points, triangles)
    assert np.allclose(normals[:4], [0, 0, 1])
