"""glTF 2.0 export: Khronos glTF-Validator clean, morph targets equal the blend shapes, weights equal the bake."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pygltflib as gl
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from usdface import ShotOptions, speak
from usdface.errors import StageError
from usdface.face import FaceEvaluator
from usdface.interchange.gltf import export_glb, glb_bytes
from usdface.usd.shot import ShotPaths

#: Where ``make setup`` installs the npm test tools (tests/node/package.json), Khronos glTF-Validator among them.
NODE_PREFIX = Path(__file__).resolve().parent / "node"
VALIDATE_JS = """
const fs = require('fs');
const path = require('path');
const validator = require(path.join(process.argv[2], 'node_modules', 'gltf-validator'));
const data = new Uint8Array(fs.readFileSync(process.argv[3]));
validator.validateBytes(data, {uri: path.basename(process.argv[3]), maxIssues: 0})
  .then((report) => { console.log(JSON.stringify(report)); })
  .catch((error) => { console.error(String(error)); process.exit(2); });
"""


@pytest.fixture(scope="session")
def gltf_validator(tmp_path_factory):
    """A function running Khronos glTF-Validator (npm ``gltf-validator``) on a file."""
    node = shutil.which("node")
    if not node:
        pytest.skip("node is needed to run Khronos glTF-Validator (npm package gltf-validator)")
    assert (NODE_PREFIX / "node_modules" / "gltf-validator").is_dir(), "'make setup' installs the npm test tools (tests/node)"
    script = tmp_path_factory.mktemp("validator") / "validate.js"
    script.write_text(VALIDATE_JS)

    def validate(path: Path) -> dict:
        done = subprocess.run([node, str(script), str(NODE_PREFIX), str(path)], capture_output=True, text=True, timeout=300, check=True)
        return json.loads(done.stdout)

    return validate


def _read(path: Path) -> tuple[gl.GLTF2, bytes]:
    document = gl.GLTF2.load_binary(str(path))
    return document, document.binary_blob()


def _accessor(document: gl.GLTF2, blob: bytes, index: int) -> np.ndarray:
    """An accessor's values as a float/uint array (sparse accessors expanded)."""
    accessor = document.accessors[index]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[accessor.type]
    dtype = np.uint32 if accessor.componentType == gl.UNSIGNED_INT else np.float32

    def view(number: int, count: int, kind: type) -> np.ndarray:
        buffer_view = document.bufferViews[number]
        return np.frombuffer(blob, dtype=kind, count=count, offset=buffer_view.byteOffset or 0)

    if accessor.bufferView is not None:
        values = view(accessor.bufferView, accessor.count * width, dtype).reshape(accessor.count, width).copy()
    else:
        values = np.zeros((accessor.count, width), dtype=dtype)
    if accessor.sparse is not None:
        rows = view(accessor.sparse.indices.bufferView, accessor.sparse.count, np.uint32)
        values[rows] = view(accessor.sparse.values.bufferView, accessor.sparse.count * width, dtype).reshape(-1, width)
    return values


def _clean(report: dict) -> None:
    issues = report["issues"]
    serious = [m for m in issues["messages"] if m["severity"] < 2]
    assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), serious[:10]


@pytest.fixture(scope="module")
def builtin_shot(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("gltf") / "shot"
    return speak("Hello, world.", folder, options=ShotOptions(fps=24, face="builtin:1"))


@pytest.fixture(scope="module")
def ict_shot(ict_dir, tmp_path_factory) -> Path:
    from usdface.face import import_ict, write_face_asset

    base = tmp_path_factory.mktemp("gltf_ict")
    face = write_face_asset(import_ict(ict_dir, identity=3), base / "ict3.usdc")
    return speak("Move the map.", base / "shot", options=ShotOptions(fps=30, face=face))


def _baked(shot: Path) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    layer_stage = Usd.Stage.Open(str(ShotPaths.of(shot).anim))
    animation = UsdSkel.Animation(layer_stage.GetPrimAtPath("/Shot/Face/Anim"))
    attribute = animation.GetBlendShapeWeightsAttr()
    frames = np.array(attribute.GetTimeSamples())
    weights = np.stack([np.asarray(attribute.Get(f), dtype=np.float32) for f in frames])
    return frames, tuple(animation.GetBlendShapesAttr().Get()), weights


def _check_structure_and_weights(shot: Path, glb: Path) -> None:
    document, blob = _read(glb)
    stage = Usd.Stage.Open(str(shot))
    meshes = [prim for prim in Usd.PrimRange(stage.GetPrimAtPath("/Shot/Face")) if prim.IsA(UsdGeom.Mesh)]
    assert [node.name for node in document.nodes] == [prim.GetName() for prim in meshes]
    frames, channels, weights = _baked(shot)
    fps = stage.GetTimeCodesPerSecond()
    assert len(document.animations) == 1
    animation = document.animations[0]
    driven = {channel.target.node: channel for channel in animation.channels}
    for number, (node, prim) in enumerate(zip(document.nodes, meshes)):
        names = [str(n) for n in UsdSkel.BindingAPI(prim).GetBlendShapesAttr().Get() or ()]
        mesh = document.meshes[node.mesh]
        targets = mesh.primitives[0].targets or []
        assert len(targets) == len(names)
        if not names:
            assert number not in driven
            continue
        assert mesh.extras["targetNames"] == names
        shapes = [UsdSkel.BlendShape(stage.GetPrimAtPath(t)) for t in UsdSkel.BindingAPI(prim).GetBlendShapeTargetsRel().GetTargets()]
        has_normals = any(len(shape.GetNormalOffsetsAttr().Get() or ()) for shape in shapes)
        assert all(("NORMAL" in target) == has_normals for target in targets)
        channel = driven[number]
        assert channel.target.path == "weights"
        sampler = animation.samplers[channel.sampler]
        times = _accessor(document, blob, sampler.input)[:, 0]
        np.testing.assert_allclose(times, (frames / fps).astype(np.float32))
        values = _accessor(document, blob, sampler.output)[:, 0].reshape(frames.size, len(names))
        columns = [channels.index(name) for name in names]
        np.testing.assert_array_equal(values, weights[:, columns])  # frame k: the baked weights exactly


def test_builtin_shot_glb_is_valid_and_carries_the_bake(builtin_shot, gltf_validator, tmp_path):
    glb = export_glb(builtin_shot, tmp_path / "hello.glb")
    assert glb.read_bytes()[:4] == b"glTF" and struct.unpack("<I", glb.read_bytes()[8:12])[0] == glb.stat().st_size
    _clean(gltf_validator(glb))
    _check_structure_and_weights(builtin_shot, glb)


def test_ict_shot_glb_is_valid_and_deforms_like_usdskel(ict_shot, gltf_validator, tmp_path):
    glb = export_glb(ict_shot.parent, tmp_path / "ict.glb")
    report = gltf_validator(glb)
    _clean(report)
    assert report["info"]["hasMorphTargets"] and report["info"]["animationCount"] == 1
    _check_structure_and_weights(ict_shot, glb)

    # Rest + sum(weight * target) at a frame equals UsdSkel's deformation (FaceEvaluator), in metres.
    stage = Usd.Stage.Open(str(ict_shot))
    scale = UsdGeom.GetStageMetersPerUnit(stage)
    evaluator = FaceEvaluator.from_stage(stage, "/Shot/Face")
    frames, _, _ = _baked(ict_shot)
    frame = int(frames[frames.size // 2])
    deformed = evaluator.evaluate(evaluator.animation_weights([frame]))
    document, blob = _read(glb)
    animation = document.animations[0]
    for node_number, node in enumerate(document.nodes):
        primitive = document.meshes[node.mesh].primitives[0]
        if not primitive.targets:
            continue
        channel = next(c for c in animation.channels if c.target.node == node_number)
        sampler = animation.samplers[channel.sampler]
        count = len(primitive.targets)
        w = _accessor(document, blob, sampler.output)[:, 0].reshape(-1, count)[frame]
        gltf_points = _accessor(document, blob, primitive.attributes.POSITION).astype(np.float64)
        for weight, target in zip(w, primitive.targets):
            if weight:
                gltf_points += weight * _accessor(document, blob, target["POSITION"])
        usd_points = deformed[f"/Shot/Face/{node.name}"][0].astype(np.float64) * scale
        # every glTF vertex is one of the USD points (split only where UVs differ)
        usd_rest = (evaluator.mesh(f"/Shot/Face/{node.name}").rest_points.astype(np.float64) * scale).astype(np.float32)
        lookup = {row.tobytes(): i for i, row in enumerate(usd_rest)}
        rest = _accessor(document, blob, primitive.attributes.POSITION)
        matched = np.array([lookup.get(row.tobytes(), -1) for row in rest])
        assert (matched >= 0).all()
        np.testing.assert_allclose(gltf_points, usd_points[matched], atol=2e-5)


def test_face_asset_exports_without_animation(builtin_shot, gltf_validator, tmp_path):
    stage = Usd.Stage.Open(str(builtin_shot))
    face_file = ShotPaths.of(builtin_shot).builtin_face
    data = glb_bytes(face_file)
    document = gl.GLTF2.load_from_bytes(data)
    assert document.animations == [] and len(document.meshes) == len(document.nodes) > 1
    still = glb_bytes(stage, animation=False)
    assert gl.GLTF2.load_from_bytes(still).animations == []
    glb = tmp_path / "face.glb"
    glb.write_bytes(data)
    _clean(gltf_validator(glb))


def test_unbaked_shot_and_non_face_are_clear_errors(builtin_shot, tmp_path):
    from usdface.usd.bake import write_anim_layer

    copy = tmp_path / "unbaked"
    shutil.copytree(builtin_shot.parent, copy)
    write_anim_layer(copy / "anim.usdc", ("x",), np.zeros((0, 1), dtype=np.float32), 24)
    with pytest.raises(StageError, match="no baked weights"):
        glb_bytes(copy)
    assert gl.GLTF2.load_from_bytes(glb_bytes(copy, animation=False)).animations == []
    plain = tmp_path / "plain.usda"
    stage = Usd.Stage.CreateNew(str(plain))
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
    stage.Save()
    with pytest.raises(StageError, match="neither a shot"):
        glb_bytes(plain)
    with pytest.raises(StageError, match="not a usdface shot"):
        glb_bytes(tmp_path)
