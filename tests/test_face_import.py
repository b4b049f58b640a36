"""`usdface face import`: glTF and USD heads that bring their own shapes become face assets as they are.

The heads are built here by third-party code (pygltflib, pxr) from the
built-in head and ICT-FaceKit's model, compressed with the npm tools
gltfpack and glTF Transform (installed by ``make setup`` under tests/node),
imported, written as assets and compared by what their weights do: every
shape at weight 1 must move the same points to the same places.
"""

from __future__ import annotations

import csv
import json
import subprocess
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pygltflib as gl
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from usdface.errors import FaceModelError, InputFileError
from usdface.face import FaceModel, builtin_face, import_ict, write_face_asset
from usdface.face.asset_compare import shape_mismatch
from usdface.face.head_import import import_head
from usdface.face.model import triangulate, vertex_normals
from usdface.face.shape_names import recognise
from usdface.usd.layers import open_stage
from usdface.visemes import viseme_set
from usdface.visemes.recipes import arkit_name

NODE_BIN = Path(__file__).resolve().parent / "node" / "node_modules" / ".bin"
#: The round trips' bound: a shape's points within this fraction of the head's size.
EXACT = 1e-5
#: Quantised files (gltfpack's 14-bit positions, Draco's default 14 bits): within a few quantisation steps.
QUANTISED = 5e-4
#: Spellings the ICT head's ARKit names are written in, in turn (Apple's name, the file's name).
SPELLINGS: tuple[Callable[[str], str], ...] = (
    lambda name: name,
    lambda name: name[0].upper() + name[1:],
    lambda name: "".join("_" + c.lower() if c.isupper() else c for c in name),
    lambda name: f"blendShape1.{name}",
    lambda name: f"ARKit_{name}",
)


# -- heads built by third-party code --------------------------------------------------------


def write_glb(model: FaceModel, path: Path, rename: Mapping[str, str], shapes: Mapping[str, np.ndarray] | None = None) -> Path:
    """``model`` as a GLB written with pygltflib: a mesh per part with normals and its material, morph targets named by ``rename``.

    Positions are stored in millimetres and turned -90 degrees about X, under
    a root node that scales by 0.001 and turns them back, so the node
    transforms must be applied for the head to come out as it went in.
    ``shapes``: dense (n, 3) offsets per file name, instead of the model's targets.
    """
    dense = dict(shapes) if shapes is not None else {rename[t.name]: _dense(model, t.name) for t in model.targets if t.name in rename}
    to_file = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # p_file = R_x(-90) p
    blob = bytearray()
    document = gl.GLTF2(asset=gl.Asset(version="2.0", generator="pygltflib test builder"))
    root = gl.Node(name="Head", scale=[0.001] * 3, rotation=[np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)], children=[])
    document.nodes.append(root)

    def accessor(values: np.ndarray, kind: str, target: int | None) -> int:
        data = np.ascontiguousarray(values)
        document.bufferViews.append(gl.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes, target=target))
        blob.extend(data.tobytes())
        blob.extend(b"\0" * (-len(blob) % 4))
        component = gl.UNSIGNED_INT if data.dtype == np.uint32 else gl.FLOAT
        extra = {"min": data.min(axis=0).tolist(), "max": data.max(axis=0).tolist()} if kind == gl.VEC3 and target == gl.ARRAY_BUFFER else {}
        document.accessors.append(gl.Accessor(bufferView=len(document.bufferViews) - 1, componentType=component, count=len(data), type=kind, **extra))
        return len(document.accessors) - 1

    for part in model.parts:
        vertices = part.vertices
        faces = model.part_faces(part)
        corners = np.repeat(np.isin(np.arange(model.face_vertex_counts.size), faces), model.face_vertex_counts)
        triangles = triangulate(model.face_vertex_counts[faces], np.searchsorted(vertices, model.face_vertex_indices[corners]))
        positions = (model.points[vertices] * 10.0) @ to_file.T
        normals = vertex_normals(model.points[vertices], triangles) @ to_file.T
        # A shape goes on the meshes it moves; one that moves nothing (a rest viseme) on the first.
        names = [name for name, offsets in dense.items() if np.abs(offsets[vertices]).max() > 0 or (part is model.parts[0] and not offsets.any())]
        targets = [{"POSITION": accessor(((dense[name][vertices] * 10.0) @ to_file.T).astype(np.float32), gl.VEC3, gl.ARRAY_BUFFER)} for name in names]
        look = part.look
        document.materials.append(gl.Material(
            name=f"{part.name}Look",
            pbrMetallicRoughness=gl.PbrMetallicRoughness(baseColorFactor=[*look.diffuse, look.opacity], metallicFactor=0.0, roughnessFactor=look.roughness),
            alphaMode=gl.BLEND if look.opacity < 1.0 else gl.OPAQUE,
        ))
        primitive = gl.Primitive(
            material=len(document.materials) - 1,
            attributes=gl.Attributes(
                POSITION=accessor(positions.astype(np.float32), gl.VEC3, gl.ARRAY_BUFFER),
                NORMAL=accessor(normals.astype(np.float32), gl.VEC3, gl.ARRAY_BUFFER),
            ),
            indices=accessor(triangles.reshape(-1).astype(np.uint32), gl.SCALAR, gl.ELEMENT_ARRAY_BUFFER),
            targets=targets or None,
        )
        document.meshes.append(gl.Mesh(name=part.name, primitives=[primitive], extras={"targetNames": names} if names else {}))
        document.nodes.append(gl.Node(name=part.name, mesh=len(document.meshes) - 1))
        root.children.append(len(document.nodes) - 1)
    document.scenes.append(gl.Scene(nodes=[0]))
    document.scene = 0
    document.buffers.append(gl.Buffer(byteLength=len(blob)))
    document.set_binary_blob(bytes(blob))
    document.save_binary(str(path))
    return path


def write_usd_head(model: FaceModel, path: Path, rename: Mapping[str, str]) -> Path:
    """``model`` as a Z-up USD head in metres, written with pxr: a mesh per part with its material, BlendShapes named by ``rename``.

    The first shape also carries an inbetween (its offsets halved at weight 0.5)
    and normal offsets, so both come through.
    """
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdSkel.Root.Define(stage, "/Character")
    stage.SetDefaultPrim(root.GetPrim())
    skeleton = UsdSkel.Skeleton.Define(stage, "/Character/Skeleton")
    geometry = UsdGeom.Xform.Define(stage, "/Character/Geometry")
    geometry.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 1.5))  # standing 1.5 m up
    to_file = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]) / 100.0  # Y-up cm -> Z-up m, front -Y
    first = next(iter(rename), None)
    for part in model.parts:
        vertices = part.vertices
        faces = model.part_faces(part)
        corners = np.repeat(np.isin(np.arange(model.face_vertex_counts.size), faces), model.face_vertex_counts)
        mesh = UsdGeom.Mesh.Define(stage, geometry.GetPath().AppendChild(part.name))
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((model.points[vertices] @ to_file.T - [0, 0, 1.5]).astype(np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(model.face_vertex_counts[faces].astype(np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.searchsorted(vertices, model.face_vertex_indices[corners]).astype(np.int32)))
        binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
        material = UsdShade.Material.Define(stage, f"/Character/Materials/{part.name}")
        surface = UsdShade.Shader.Define(stage, material.GetPath().AppendChild("Surface"))
        surface.CreateIdAttr("UsdPreviewSurface")
        surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*part.look.diffuse))
        surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(part.look.roughness)
        surface.CreateInput("opacity", Sdf.ValueTypeNames.Float).Set(part.look.opacity)
        material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
        names, paths = [], []
        for target in model.targets:
            if target.name not in rename:
                continue
            inside = np.isin(target.indices, vertices)
            if not inside.any():
                continue
            shape = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(f"shape{len(names)}"))
            local = np.searchsorted(vertices, target.indices[inside])
            offsets = (target.offsets[inside] @ to_file.T).astype(np.float32)
            shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(offsets))
            shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(local.astype(np.int32)))
            if target.name == first:
                shape.CreateInbetween("half").SetWeight(0.5)
                shape.GetInbetween("half").SetOffsets(Vt.Vec3fArray.FromNumpy(offsets * 0.5))
            names.append(rename[target.name])
            paths.append(shape.GetPath())
        binding.CreateBlendShapesAttr(Vt.TokenArray(names))
        binding.CreateBlendShapeTargetsRel().SetTargets(paths)
    stage.Save()
    return path


def _dense(model: FaceModel, name: str) -> np.ndarray:
    target = model.target(name)
    offsets = np.zeros_like(model.points)
    offsets[target.indices] = target.offsets
    return offsets


def npm_tool(name: str) -> str:
    tool = NODE_BIN / name
    assert tool.is_file(), f"{tool} is missing: 'make setup' installs the npm test tools (tests/node)"
    return str(tool)


# -- comparing what weights do ---------------------------------------------------------------


def assert_same_deformation(expected: Path, actual: Path, channels: Mapping[str, str], bound: float, weight: float = 1.0) -> float:
    """Every shape of ``expected`` (keys) moves the same points as its ``actual`` counterpart (values), within ``bound`` of the head size."""
    mismatch = shape_mismatch(expected, actual, channels, weight)
    assert mismatch <= bound, f"{actual}: points off by {mismatch:.2e} of the head size (bound {bound:g})"
    return mismatch


def test_shape_mismatch_sees_a_shape_that_moved(builtin, tmp_path):
    model, expected = builtin
    weaker = write_face_asset(model, tmp_path / "weaker.usdc", per_target_modifier={"MBP": 0.98})
    assert shape_mismatch(expected, weaker, {"AA": "AA"}) < EXACT
    assert shape_mismatch(expected, weaker, {"MBP": "MBP"}) > 10 * EXACT  # a lip closure 2 % weaker is ten times the bound


# -- fixtures --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def builtin(tmp_path_factory) -> tuple[FaceModel, Path]:
    """The built-in head and its asset."""
    model = builtin_face(0)
    return model, write_face_asset(model, tmp_path_factory.mktemp("builtin") / "builtin.usdc")


@pytest.fixture(scope="module")
def builtin_glb(builtin, tmp_path_factory) -> Path:
    """The built-in head as a third-party GLB with its fd16 visemes and expressions, named as they are."""
    model, _ = builtin
    return write_glb(model, tmp_path_factory.mktemp("glb") / "head.glb", {name: name for name in model.target_names})


@pytest.fixture(scope="module")
def ict_model(ict_dir, user_cache) -> FaceModel:
    return import_ict(ict_dir)


@pytest.fixture(scope="module")
def ict_asset(ict_model, tmp_path_factory) -> Path:
    """The ICT-FaceKit model's own asset: what its imported copies must match."""
    return write_face_asset(ict_model, tmp_path_factory.mktemp("ict") / "expected.usdc")


# -- round trips ------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.needs_shared
def test_ict_glb_with_arkit_morphs_in_every_spelling_imports_every_shape(ict_model, ict_asset, tmp_path):
    rename = {name: SPELLINGS[number % len(SPELLINGS)](arkit_name(name)) for number, name in enumerate(ict_model.target_names)}
    head = write_glb(ict_model, tmp_path / "ict.glb", rename)
    imported = import_head(head)
    assert sorted(imported.target_names) == sorted(arkit_name(name) for name in ict_model.target_names)
    assert len(imported.parts) == len(ict_model.parts)
    assert {part.name: part.kind for part in imported.parts} == {part.name: part.kind for part in ict_model.parts}
    looks = {part.name: part.look for part in ict_model.parts}
    for part in imported.parts:  # the materials' colours and opacities (a transparent cornea) come along
        assert np.allclose(part.look.diffuse, looks[part.name].diffuse, atol=1e-6) and part.look.opacity == looks[part.name].opacity
    actual = write_face_asset(imported, tmp_path / "imported.usdc")
    assert_same_deformation(ict_asset, actual, {name: arkit_name(name) for name in ict_model.target_names}, EXACT)


@pytest.mark.slow
@pytest.mark.needs_shared
def test_ict_usd_head_with_blendshapes_imports_every_shape(ict_model, ict_asset, tmp_path):
    rename = {name: f"{arkit_name(name)}" if number % 2 else f"Head_{name}" for number, name in enumerate(ict_model.target_names)}
    head = write_usd_head(ict_model, tmp_path / "ict.usda", rename)
    imported = import_head(head)
    assert sorted(imported.target_names) == sorted(arkit_name(name) for name in ict_model.target_names)
    actual = write_face_asset(imported, tmp_path / "imported.usdc")
    channels = {name: arkit_name(name) for name in ict_model.target_names}
    assert_same_deformation(ict_asset, actual, channels, EXACT)
    first = next(iter(rename))
    assert imported.target(arkit_name(first)).inbetweens[0].weight == 0.5


def test_builtin_glb_imports_its_visemes_and_drives_the_same_points(builtin, builtin_glb, tmp_path):
    model, expected = builtin
    imported = import_head(builtin_glb)
    assert imported.target_names == model.target_names
    assert imported.metadata["visemeSet"] == "fd16"
    assert json.loads(imported.metadata["recognisedShapes"])["expression"] == ["blink", "browRaise", "smileClosed"]
    assert [part.name for part in imported.parts] == [part.name for part in model.parts]
    assert imported.vertex_count == model.vertex_count
    actual = write_face_asset(imported, tmp_path / "imported.usdc")
    assert_same_deformation(expected, actual, {name: name for name in model.target_names}, EXACT)


@pytest.mark.slow
def test_usd_head_with_blendshapes_imports_with_inbetweens(builtin, tmp_path):
    model, expected = builtin
    rename = {name: f"blendShape1.{name}" for name in model.target_names}
    imported = import_head(write_usd_head(model, tmp_path / "head.usda", rename))
    assert imported.target_names == model.target_names
    for ours, theirs in zip(imported.parts, model.parts):  # the bound UsdPreviewSurface gives each part's look
        assert np.allclose(ours.look.diffuse, theirs.look.diffuse, atol=1e-6) and ours.look.opacity == theirs.look.opacity
    actual = write_face_asset(imported, tmp_path / "imported.usdc")
    channels = {name: name for name in model.target_names}
    assert_same_deformation(expected, actual, channels, EXACT)
    # The first shape's inbetween (half its offsets at 0.5) came through: a quarter weight moves it a quarter.
    first = model.target_names[0]
    assert imported.target(first).inbetweens[0].weight == 0.5
    assert_same_deformation(expected, actual, {first: first}, EXACT, weight=0.25)


@pytest.mark.slow
def test_usdface_glb_export_imports_back_with_uvs_normals_and_part_kinds(builtin, tmp_path, run_cli):
    from usdface.interchange.gltf import export_glb

    model, expected = builtin
    glb = export_glb(expected, tmp_path / "exported.glb", animation=False)
    imported = import_head(glb)
    assert [(part.name, part.kind) for part in imported.parts] == [(part.name, part.kind) for part in model.parts]
    assert imported.vertex_count == model.vertex_count  # the export's UV seams joined again
    assert imported.uvs is not None and imported.uv_indices is not None and imported.normals is not None
    assert all(target.normal_offsets is not None for target in imported.targets if target.indices.size)  # the export's NORMAL deltas
    run_cli("face", "import", str(glb), "-o", str(tmp_path / "imported.usdc"))
    assert_same_deformation(expected, tmp_path / "imported.usdc", {name: name for name in model.target_names}, EXACT)


def skin_glb(source: Path, path: Path, joint_translation: list[float]) -> Path:
    """``source`` with every mesh skinned to one joint under the root (weight 1), the mesh nodes scaled by 5.

    glTF ignores a skinned mesh's own node transform: the joint poses it.
    """
    document = gl.GLTF2().load(str(source))
    blob = bytearray(document.binary_blob())
    joint = len(document.nodes)
    document.nodes.append(gl.Node(name="Jaw", translation=joint_translation))
    document.nodes[0].children.append(joint)
    document.skins.append(gl.Skin(joints=[joint]))

    def accessor(values: np.ndarray, kind: str, component: int) -> int:
        document.bufferViews.append(gl.BufferView(buffer=0, byteOffset=len(blob), byteLength=values.nbytes, target=gl.ARRAY_BUFFER))
        blob.extend(values.tobytes())
        blob.extend(b"\0" * (-len(blob) % 4))
        document.accessors.append(gl.Accessor(bufferView=len(document.bufferViews) - 1, componentType=component, count=len(values), type=kind))
        return len(document.accessors) - 1

    for node in document.nodes:
        if node.mesh is None:
            continue
        node.skin, node.scale = 0, [5.0, 5.0, 5.0]
        for primitive in document.meshes[node.mesh].primitives:
            count = document.accessors[primitive.attributes.POSITION].count
            primitive.attributes.JOINTS_0 = accessor(np.zeros((count, 4), dtype=np.uint16), gl.VEC4, gl.UNSIGNED_SHORT)
            primitive.attributes.WEIGHTS_0 = accessor(np.tile(np.float32([1, 0, 0, 0]), (count, 1)), gl.VEC4, gl.FLOAT)
    document.buffers[0].byteLength = len(blob)
    document.set_binary_blob(bytes(blob))
    document.save_binary(str(path))
    return path


def test_skinned_glb_is_posed_by_its_joints_not_its_node_transforms(builtin, builtin_glb, tmp_path):
    model, _ = builtin
    plain = import_head(builtin_glb)
    # The joint sits 100 mm along the root's local +Z, which the root turns to -Y and scales to 10 cm.
    skinned = import_head(skin_glb(builtin_glb, tmp_path / "skinned.glb", [0.0, 0.0, 100.0]))
    assert skinned.target_names == plain.target_names
    np.testing.assert_allclose(skinned.points, plain.points - [0.0, 10.0, 0.0], atol=1e-4)
    for name in plain.target_names:
        np.testing.assert_allclose(skinned.target(name).offsets, plain.target(name).offsets, atol=1e-5)


def test_weld_joins_uv_seams_keeps_lip_slits_and_drops_degenerate_faces():
    from usdface.face.head_import import weld
    from usdface.face.shaped_meshes import MeshShape, ShapedMesh

    # Two triangles sharing the edge 1-2, whose copy 3-4 is split for the UVs; vertex 5 sits on 0 but opens
    # with the shape (a lip slit); the last triangle repeats a vertex.
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0], [1, 1, 0]], dtype=float)
    opening = np.zeros_like(points)
    opening[5] = [0, -0.5, 0]
    uvs = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [0, 0.5], [0, 0], [1, 1]], dtype=float)
    mesh = ShapedMesh("Lips", points, np.array([3, 3, 3]), np.array([0, 1, 2, 3, 6, 4, 5, 5, 6]), None, uvs, None, (MeshShape("open", opening),))
    welded = weld(mesh)
    assert welded.points.shape[0] == 5  # 3 and 4 joined to 1 and 2; 5 kept apart from 0
    assert welded.face_vertex_indices.tolist() == [0, 1, 2, 1, 4, 2]
    assert welded.uvs[welded.uv_indices].tolist() == [[0, 0], [1, 0], [0, 1], [0.5, 0], [1, 1], [0, 0.5]]
    assert welded.shapes[0].offsets[3].tolist() == [0, -0.5, 0]


# -- glTF as it is shipped ----------------------------------------------------------------------


@pytest.mark.parametrize(("tool", "arguments", "extension", "bound"), [
    ("gltfpack", ["-kn", "-noq", "-c"], "EXT_meshopt_compression", EXACT),
    ("gltfpack", ["-kn", "-cc"], "KHR_mesh_quantization", QUANTISED),
    ("gltf-transform", ["draco"], "KHR_draco_mesh_compression", QUANTISED),
])
@pytest.mark.slow
def test_compressed_glb_gives_the_same_asset(builtin, builtin_glb, tmp_path, tool, arguments, extension, bound):
    model, expected = builtin
    packed = tmp_path / "packed.glb"
    command = [npm_tool(tool), "-i", str(builtin_glb), "-o", str(packed), *arguments] if tool == "gltfpack" else [npm_tool(tool), *arguments, str(builtin_glb), str(packed)]
    subprocess.run(command, check=True, capture_output=True, timeout=300)
    used = gl.GLTF2().load(str(packed)).extensionsUsed or []
    assert extension in used
    imported = import_head(packed)
    assert sorted(imported.target_names) == sorted(model.target_names)
    uncompressed = import_head(builtin_glb)
    assert sorted((part.name, part.kind) for part in imported.parts) == sorted((part.name, part.kind) for part in uncompressed.parts)
    actual = write_face_asset(imported, tmp_path / "imported.usdc")
    assert_same_deformation(expected, actual, {name: name for name in model.target_names}, bound)


# -- names -------------------------------------------------------------------------------------


def oculus_head(model: FaceModel, path: Path) -> Path:
    """The built-in head with Oculus's 15 ``viseme_*`` morphs (each its fd16 representative's shape) and ARKit's jawOpen and blinks."""
    oculus = viseme_set("oculus15")
    shapes = {f"viseme_{viseme}": (_dense(model, oculus.representative_fd16[viseme]) if viseme != oculus.rest else np.zeros_like(model.points))
              for viseme in oculus.visemes}
    shapes |= {"jawOpen": _dense(model, "AA"), "eyeBlinkLeft": 0.5 * _dense(model, "blink"), "eyeBlinkRight": 0.5 * _dense(model, "blink")}
    return write_glb(model, path, {}, shapes)


@pytest.mark.slow
def test_glb_with_oculus_visemes_speaks_with_those_shapes(builtin, tmp_path, run_cli):
    model, _ = builtin
    head = oculus_head(model, tmp_path / "oculus.glb")
    asset = tmp_path / "oculus.usdc"
    run_cli("face", "import", str(head), "-o", str(asset))
    info = run_cli("face", "info", str(asset)).stdout
    assert "oculus15 visemes (14), driven directly" in info and "left out: viseme_sil" in info
    run_cli("speak", "Pop music.", "--face", str(asset), "-o", str(tmp_path / "shot"))
    channels, weights = baked_weights(tmp_path / "shot")
    assert set(channels) == set(viseme_set("oculus15").visemes) - {"sil"} | {"jawOpen", "eyeBlinkLeft", "eyeBlinkRight"}
    # Both kinds present: the visemes drive the Oculus shapes directly, not the ARKit jaw as well.
    assert not weights[:, channels.index("jawOpen")].any()
    # "Pop music": P, P and M close the lips fully; every frame's weights sit on the Oculus channels.
    assert weights[:, channels.index("PP")].max() >= 0.99
    assert weights[:, channels.index("aa")].max() > 0.3 and weights[:, channels.index("ou")].max() > 0.3


def test_names_override_the_guess(builtin, tmp_path):
    model, _ = builtin
    rename = {"AA": "mouth_A", "MBP": "lips_closed"} | {name: name for name in model.target_names if name not in ("AA", "MBP")}
    head = write_glb(model, tmp_path / "head.glb", rename)
    with pytest.raises(FaceModelError, match="fd16 lacks AA MBP"):
        import_head(head)  # two visemes under names of their own: no set is complete, nothing to speak with
    named = import_head(head, {"mouth_A": "fd16:AA", "lips_closed": "fd16:MBP", "smileClosed": ""})
    assert named.metadata["visemeSet"] == "fd16"
    assert {"AA", "MBP"} <= set(named.target_names) and "smileClosed" not in named.target_names
    assert ["smileClosed", "left out by --names"] in json.loads(named.metadata["ignoredShapes"])
    with pytest.raises(FaceModelError, match="does not have"):
        import_head(head, {"no_such_shape": "jawOpen"})
    with pytest.raises(FaceModelError, match="neither an ARKit name"):
        import_head(head, {"mouth_A": "not a name"})


def test_recognition_of_spellings_and_prefixes():
    found = recognise(["JawOpen", "jaw_open", "blendShape1.mouthSmile_L", "Head:EyeBlinkRight", "vrc.v_pp", "custom shape"])
    kinds = {shape.source: (shape.name, shape.kind) for shape in found.shapes}
    assert kinds["JawOpen"] == ("jawOpen", "arkit")
    assert kinds["blendShape1.mouthSmile_L"] == ("mouthSmileLeft", "arkit")
    assert kinds["Head:EyeBlinkRight"] == ("eyeBlinkRight", "arkit")
    assert kinds["custom shape"] == ("custom_shape", "other")
    assert ("jaw_open", "names the same shape as JawOpen (jawOpen)") in found.ignored
    assert found.viseme_set is None  # one Oculus viseme is not a set


# -- end to end --------------------------------------------------------------------------------


def synthetic_arkit_head(model: FaceModel, path: Path) -> Path:
    """The built-in head with a few ARKit-named morphs made of its own shapes (no ICT-FaceKit needed)."""
    shapes = {
        "jawOpen": _dense(model, "AA"), "mouthClose": _dense(model, "MBP"), "mouthFunnel": _dense(model, "OW"),
        "mouthPucker": _dense(model, "SH"), "mouthStretch_L": 0.5 * _dense(model, "IY"), "mouthStretch_R": 0.5 * _dense(model, "IY"),
        "mouthRollLower": _dense(model, "FV"), "eyeBlink_L": 0.5 * _dense(model, "blink"), "eyeBlink_R": 0.5 * _dense(model, "blink"),
    }
    return write_glb(model, path, {}, shapes)


def baked_weights(shot: Path) -> tuple[list[str], np.ndarray]:
    """The channels and (frames, channels) weights a shot baked."""
    stage = open_stage(shot / "anim.usdc")  # held: a schema object does not keep its stage alive
    animation = UsdSkel.Animation(stage.GetPrimAtPath("/Shot/Face/Anim"))
    attribute = animation.GetBlendShapeWeightsAttr()
    return list(animation.GetBlendShapesAttr().Get()), np.stack([np.asarray(attribute.Get(t)) for t in attribute.GetTimeSamples()])


@pytest.mark.slow
def test_arkit_head_speaks_through_the_recipes(builtin, tmp_path, run_cli):
    model, _ = builtin
    head = synthetic_arkit_head(model, tmp_path / "arkit.glb")
    asset = tmp_path / "arkit.usdc"
    printed = run_cli("face", "import", str(head), "-o", str(asset)).stderr
    assert "ARKit shapes (9), driving the visemes through the ARKit recipes" in printed
    run_cli("speak", "Bob hopes you feel fine.", "--face", str(asset), "-o", str(tmp_path / "shot"))
    channels, weights = baked_weights(tmp_path / "shot")
    assert "mouthStretchLeft" in channels and "eyeBlinkLeft" in channels
    for channel in ("jawOpen", "mouthClose", "mouthFunnel", "mouthRollLower"):
        assert weights[:, channels.index(channel)].max() >= 0.05, channel


@pytest.mark.slow
@pytest.mark.needs_shared
def test_imported_ict_head_speaks_and_exports_live_link_curves(ict_model, tmp_path, run_cli):
    head = write_glb(ict_model, tmp_path / "ict.glb", {name: arkit_name(name) for name in ict_model.target_names})
    asset = tmp_path / "ict.usdc"
    run_cli("face", "import", str(head), "-o", str(asset))
    run_cli("speak", "Bob hopes you feel fine.", "--face", str(asset), "-o", str(tmp_path / "shot"))
    run_cli("export", str(tmp_path / "shot"), "--format", "livelink", "-o", str(tmp_path / "take.csv"))
    with open(tmp_path / "take.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    channels, weights = baked_weights(tmp_path / "shot")
    assert len(rows) == weights.shape[0]
    for curve, channel in (("JawOpen", "jawOpen"), ("MouthClose", "mouthClose"), ("MouthFunnel", "mouthFunnel")):
        column = np.array([float(row[curve]) for row in rows])
        assert column.max() > 0.05, curve
        np.testing.assert_allclose(column, weights[:, channels.index(channel)], atol=1e-5)


# -- bad input -----------------------------------------------------------------------------------


@pytest.mark.slow
def test_truncated_or_foreign_files_get_clear_errors(builtin_glb, tmp_path, run_cli):
    truncated = tmp_path / "truncated.glb"
    truncated.write_bytes(builtin_glb.read_bytes()[: builtin_glb.stat().st_size // 2])
    result = run_cli("face", "import", str(truncated), "-o", str(tmp_path / "x.usdc"), check=False)
    assert result.returncode == InputFileError.exit_code and "truncated" in result.stderr, result.stderr
    result = run_cli("face", "adapt", str(truncated), "--landmarks", "auto", "-o", str(tmp_path / "x.usdc"), check=False)
    assert result.returncode == InputFileError.exit_code and "truncated" in result.stderr, result.stderr  # adapt's reader too
    text = tmp_path / "notes.glb"
    text.write_text("these are not the shapes you are looking for\n")
    result = run_cli("face", "import", str(text), "-o", str(tmp_path / "x.usdc"), check=False)
    assert result.returncode == InputFileError.exit_code and "neither a GLB file nor glTF JSON" in result.stderr
    json_list = tmp_path / "list.gltf"
    json_list.write_text("[1, 2, 3]")
    result = run_cli("face", "import", str(json_list), "-o", str(tmp_path / "x.usdc"), check=False)
    assert result.returncode == InputFileError.exit_code and "not a glTF document" in result.stderr
    obj = tmp_path / "head.obj"
    obj.write_text("v 0 0 0\n")
    result = run_cli("face", "import", str(obj), "-o", str(tmp_path / "x.usdc"), check=False)
    assert result.returncode == InputFileError.exit_code and "face import reads glTF" in result.stderr
    assert not (tmp_path / "x.usdc").exists()


def test_head_without_recognisable_shapes_is_refused_with_a_pointer_to_adapt(builtin, tmp_path, run_cli):
    model, _ = builtin
    plain = write_glb(model, tmp_path / "plain.glb", {"AA": "Key 1", "MBP": "Key 2"})
    result = run_cli("face", "import", str(plain), "-o", str(tmp_path / "x.usdc"), check=False)
    assert result.returncode == FaceModelError.exit_code, result.stderr
    assert "usdface face adapt" in result.stderr and "Key 1" in result.stderr
    no_shapes = write_usd_head(model, tmp_path / "plain.usda", {})
    with pytest.raises(FaceModelError, match="face adapt"):
        import_head(no_shapes)
