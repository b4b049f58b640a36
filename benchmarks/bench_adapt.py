"""Adapting a face onto a head of another topology: the ICT-FaceKit generic's 53 shapes onto identity 3's skin remeshed (a quarter of the triangles; about 27k and 100k points), time and error against eq. 7.3 on the original topology."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from usdface.face import import_ict
from usdface.face.adapt import LANDMARK_NAMES, adapt, ict_source, skin_mesh
from usdface.face.adapt_quality import compare, remesh_skin
from usdface.face.mesh_io import HeadMesh
from usdface.visemes.names import FD16_VISEMES
from usdface.visemes.recipes import recipes_for_channels

from .harness import Row

ICT_DIR = Path(__file__).resolve().parent.parent.parent / "shared" / "assets" / "ict-facekit" / "FaceXModel"
IDENTITY = 3


def _resampled(model, points_wanted: int) -> HeadMesh:
    """The skin subdivided (loop-free midpoint split) until it has more points than wanted, then decimated to about that many."""
    import fast_simplification
    import trimesh

    vertices, triangles = skin_mesh(model, [model.part("Skin")])
    points = model.points[vertices]
    while points.shape[0] < points_wanted:
        points, triangles = trimesh.remesh.subdivide(points, triangles)
    keep = points_wanted / points.shape[0]
    points, triangles = fast_simplification.simplify(points.astype(np.float32), triangles.astype(np.int32), target_reduction=1.0 - keep)
    triangles = np.asarray(triangles, dtype=np.int64)
    return HeadMesh(np.asarray(points, dtype=np.float64), np.full(triangles.shape[0], 3, dtype=np.int64), triangles.reshape(-1), name="ict_resampled")


def run(quick: bool) -> list[Row]:
    if not (ICT_DIR / "generic_neutral_mesh.obj").is_file():
        return [Row("adapt", "skipped", note=f"ICT-FaceKit asset not present at {ICT_DIR}")]
    specific = import_ict(ICT_DIR, identity=IDENTITY)
    source = ict_source(ICT_DIR)
    marks = {name: specific.points[source.landmarks[name]] for name in LANDMARK_NAMES}
    recipes = recipes_for_channels(specific.target_names)
    shapes = {"jawOpen": {"jawOpen": 1.0}, "eyeBlink": {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}}
    shapes.update({name: recipes[name] for name in FD16_VISEMES})
    mouth = specific.points[[source.landmarks[f"multiPie{number:02d}"] for number in range(48, 68)]]
    heads = [("a quarter of the skin's triangles", remesh_skin(specific, ("Skin",), keep=0.25))]
    heads.append(("resampled to ~27k points", _resampled(specific, 27_000)))
    if not quick:
        heads.append(("resampled to ~100k points", _resampled(specific, 100_000)))
    rows = []
    for label, head in heads:
        started = time.perf_counter()
        model = adapt(head, source, marks)
        seconds = time.perf_counter() - started
        errors = compare(model, specific, head.points, head, shapes, mouth)
        pooled, jaw = errors["all"], errors["jawOpen"]
        rows.append(Row(
            "adapt",
            f"ICT generic -> identity {IDENTITY} skin, {label} ({head.points.shape[0]:,} points, {head.face_vertex_counts.size:,} triangles), 53 shapes",
            metrics={
                "adapt_s": seconds,
                "lips_rms_mm": pooled.lips_rms, "lips_p95_mm": pooled.lips_p95,
                "face_rms_mm": pooled.face_rms, "face_p95_mm": pooled.face_p95,
                "jawOpen_lips_rms_mm": jaw.lips_rms, "jawOpen_lips_p95_mm": jaw.lips_p95, "jawOpen_face_rms_mm": jaw.face_rms,
            },
            note="errors over jawOpen, eyeBlink and the 16 visemes vs eq. 7.3 resampled by closest point; goal lips RMS <= 0.5, p95 <= 1.5, face RMS <= 0.5 mm",
        ))
    return rows
