"""Face evaluation: usdface's FaceEvaluator vs UsdSkel.BakeSkinning on the ICT-FaceKit and built-in heads, and ICT import cold vs cached."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from usdface.face import FaceEvaluator, FaceModel, builtin_face, import_ict, write_face_asset
from usdface.face.reference import bake_reference
from usdface.usd.layers import open_stage

from .harness import Row, best_time

ICT_DIR = Path(__file__).resolve().parent.parent.parent / "shared" / "assets" / "ict-facekit" / "FaceXModel"
FRAMES = 1000


def run(quick: bool) -> list[Row]:
    bake_frames = 100 if quick else FRAMES
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        previous = os.environ.get("USDFACE_CACHE_DIR")
        os.environ["USDFACE_CACHE_DIR"] = str(Path(tmp) / "cache")  # start from an empty cache
        try:
            if (ICT_DIR / "generic_neutral_mesh.obj").is_file():
                started = time.perf_counter()
                model = import_ict(ICT_DIR)  # parses the OBJs and fills the cache
                cold = time.perf_counter() - started
                cached = best_time(lambda: import_ict(ICT_DIR), repeat=3)
                rows.append(Row("face", "ICT-FaceKit import (64 OBJ files: neutral, 53 shapes, 10 identities)",
                                metrics={"cold_s": cold, "cached_s": cached}, ratios={"cold/cached": cold / cached}))
                rows.append(_evaluator_vs_bake(model, Path(tmp) / "ict.usdc", bake_frames, "ICT-FaceKit head"))
            build = best_time(lambda: builtin_face(1), repeat=1)
            note = f"generic head generated (empty cache) and variant 1 transferred in {build:.2f} s"
            rows.append(_evaluator_vs_bake(builtin_face(0), Path(tmp) / "builtin.usdc", min(bake_frames, 200), "built-in head", note))
        finally:
            if previous is None:
                os.environ.pop("USDFACE_CACHE_DIR", None)
            else:
                os.environ["USDFACE_CACHE_DIR"] = previous
    return rows


def _evaluator_vs_bake(model: FaceModel, path: Path, bake_frames: int, label: str, note: str = "") -> Row:
    write_face_asset(model, path)
    evaluator = FaceEvaluator.from_stage(open_stage(path))
    weights = np.random.default_rng(1).random((FRAMES, len(evaluator.channels)), dtype=np.float32)

    def evaluate() -> None:
        for _ in evaluator.iter_evaluate(weights, chunk_frames=250):
            pass

    ours = best_time(evaluate, repeat=3, warmup=1)
    baked, bake_seconds = bake_reference(path, weights[:bake_frames])
    evaluated = evaluator.evaluate(weights[:bake_frames])
    size = float(np.ptp(np.concatenate([mesh.rest_points for mesh in evaluator.meshes]), axis=0).max())
    error = max(float(np.abs(baked[key] - evaluated[key]).max()) for key in baked) / size
    ours_fps, bake_fps = FRAMES / ours, bake_frames / bake_seconds
    points = sum(mesh.rest_points.shape[0] for mesh in evaluator.meshes)
    return Row(
        "face",
        f"evaluate {label} ({points:,} points, {len(evaluator.channels)} shapes): {FRAMES} frames, Bake {bake_frames}",
        metrics={"evaluator_fps": ours_fps, "bake_fps": bake_fps, "max_error_rel": error},
        ratios={"evaluator/bake": ours_fps / bake_fps},
        note=f"goal >= 2,000 fps and >= 3x Bake, error <= 1e-5 of the head size{'; ' + note if note else ''}",
    )
