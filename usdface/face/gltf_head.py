"""Reading a head's meshes and morph targets from glTF 2.0 (``.gltf`` or ``.glb``).

Every mesh instance of the default scene becomes a :class:`ShapedMesh` in
world space (the nodes' transforms applied; a skinned mesh posed by its
joints' bind transforms, as glTF defines it), converted from glTF's metres
to centimetres. Each primitive is one mesh; its morph targets keep the
names of ``mesh.extras.targetNames`` (the convention of three.js, Blender
and most exporters), or ``target<k>`` where a file names none. A node's
``extras.usdface.part``, which usdface's own export writes, states its part kind.

Accessors are read as the glTF specification lays them out (strides,
normalised integers, sparse substitution), which also covers
``KHR_mesh_quantization``. Compressed files are decoded with their
libraries: ``EXT_meshopt_compression`` buffer views with meshoptimizer,
``KHR_draco_mesh_compression`` primitives with DracoPy. A primitive's
material gives its part's look (base colour, roughness, opacity). The file
is checked first, so that a truncated or foreign file gets a clear error, and
so is every index and length it gives.
"""

from __future__ import annotations

import base64
import json
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FaceModelError, InputFileError
from ..visemes.names import GLTF_EXTRAS
from .model import PartLook
from .shaped_meshes import MeshShape, ShapedMesh

GLB_MAGIC = b"glTF"
JSON_CHUNK = 0x4E4F534A
BIN_CHUNK = 0x004E4942
COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
COMPONENT_TYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
#: Extensions this reader decodes; a file that requires any other is refused.
SUPPORTED_EXTENSIONS = ("KHR_mesh_quantization", "EXT_meshopt_compression", "KHR_meshopt_compression", "KHR_draco_mesh_compression")
#: Extensions of materials and textures, which a face import does not read, so a file may require them.
UNREAD_PREFIXES = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "MSFT_texture_")
MESHOPT = ("EXT_meshopt_compression", "KHR_meshopt_compression")
DRACO = "KHR_draco_mesh_compression"
TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN = 4, 5, 6
CENTIMETRES_PER_METRE = 100.0


def read_gltf_head(path: str | os.PathLike[str]) -> tuple[tuple[ShapedMesh, ...], dict[str, str]]:
    """The meshes of the glTF file at ``path`` with their morph targets, in centimetres, and the part kinds its nodes state."""
    path = Path(path)
    document = load_gltf(path)
    meshes: list[ShapedMesh] = []
    kinds: dict[str, str] = {}
    try:
        reader = _Reader(document, path)
        for node, world in reader.mesh_nodes():
            found = reader.node_meshes(node, world)
            extras = document.nodes[node].extras
            stated = extras.get(GLTF_EXTRAS) if isinstance(extras, dict) else None
            if isinstance(stated, dict) and isinstance(stated.get("part"), str):
                kinds.update((mesh.name, stated["part"]) for mesh in found)
            meshes.extend(found)
    except (TypeError, ValueError, KeyError, IndexError, AttributeError) as exc:
        # A property of the wrong JSON type (a string for a list, an object for a number, ...).
        raise InputFileError(f"{path}: malformed glTF document ({exc.__class__.__name__}: {str(exc)[:200]})") from exc
    if not meshes:
        raise FaceModelError(f"{path}: the glTF scene holds no triangle meshes")
    return tuple(meshes), kinds


# -- the file ------------------------------------------------------------------------------


class GltfObject(dict):
    """A glTF JSON object whose properties read as attributes; an absent property reads as None (glTF's default).

    A property named like a dict method (a sparse accessor's ``values``) is read by key.
    """

    def __getattr__(self, key: str) -> Any:
        return self.get(key)


@dataclass(frozen=True)
class GltfDocument:
    """A glTF document: its JSON (``GltfObject`` all the way down) and the GLB's binary chunk."""

    json: GltfObject
    blob: bytes | None

    def __getattr__(self, key: str) -> Any:
        return self.json.get(key)


def load_gltf(path: Path) -> GltfDocument:
    """The glTF document at ``path``; clear errors (exit 66) for a truncated or foreign file.

    The JSON is read with the standard library: building pygltflib's
    dataclasses took most of the time of importing a 53-shape head.
    """
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputFileError(f"cannot read {path}: {exc.strerror}") from exc
    if data[:4] == GLB_MAGIC:
        text, blob = _glb_chunks(path, data)
    else:
        text, blob = data, None
    document = GltfDocument(_json_document(path, text), blob)
    asset = document.asset
    version = str(asset.get("version", "")) if isinstance(asset, dict) else ""
    if not version.startswith("2."):
        raise InputFileError(f"{path}: glTF version {version or 'unknown'} is not 2.x")
    required = document.extensionsRequired or []
    if not isinstance(required, list):
        raise InputFileError(f"{path}: extensionsRequired is not a list")
    unsupported = sorted({str(name) for name in required if str(name) not in SUPPORTED_EXTENSIONS and not str(name).startswith(UNREAD_PREFIXES)})
    if unsupported:
        raise InputFileError(f"{path} requires glTF extensions usdface does not read: {', '.join(unsupported)}")
    return document


def _glb_chunks(path: Path, data: bytes) -> tuple[bytes, bytes | None]:
    """The JSON text and binary chunk of a GLB file (its header and chunk lengths checked)."""
    if len(data) < 20:
        raise InputFileError(f"{path} is truncated: {len(data)} bytes, shorter than a GLB header")
    _, version, length = struct.unpack_from("<4sII", data)
    if version != 2:
        raise InputFileError(f"{path}: GLB version {version} is not 2")
    if length > len(data):
        raise InputFileError(f"{path} is truncated: its header says {length} bytes, the file has {len(data)}")
    chunks: dict[int, bytes] = {}
    offset = 12
    while offset + 8 <= length:
        size, kind = struct.unpack_from("<II", data, offset)
        if offset + 8 + size > length:
            raise InputFileError(f"{path} is truncated: a chunk of {size} bytes runs past the file's end")
        chunks.setdefault(kind, data[offset + 8 : offset + 8 + size])
        offset += 8 + size
    if JSON_CHUNK not in chunks:
        raise InputFileError(f"{path} is not a valid GLB file: it has no JSON chunk")
    return chunks[JSON_CHUNK], chunks.get(BIN_CHUNK)


def _json_document(path: Path, data: bytes) -> GltfObject:
    try:
        parsed = json.loads(data.decode("utf-8-sig"), object_hook=GltfObject)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise InputFileError(f"{path} is neither a GLB file nor glTF JSON ({exc.__class__.__name__})") from exc
    # object_hook makes every JSON object a GltfObject: anything else at the top is a list, string or number.
    if not isinstance(parsed, GltfObject) or "asset" not in parsed:
        raise InputFileError(f"{path} is JSON but not a glTF document (no 'asset')")
    return parsed


# -- the scene -----------------------------------------------------------------------------


def _node_matrix(node: GltfObject) -> np.ndarray:
    """A node's local 4x4 matrix (column vectors): its ``matrix``, else T·R·S."""
    if node.matrix is not None:
        return np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T
    matrix = np.eye(4)
    if node.scale is not None:
        matrix = np.diag([*map(float, node.scale), 1.0])
    if node.rotation is not None:
        x, y, z, w = map(float, node.rotation)
        rotation = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])
        rotate = np.eye(4)
        rotate[:3, :3] = rotation
        matrix = rotate @ matrix
    if node.translation is not None:
        translate = np.eye(4)
        translate[:3, 3] = list(map(float, node.translation))
        matrix = translate @ matrix
    return matrix


def world_matrices(document: GltfDocument) -> dict[int, np.ndarray]:
    """Every node of the default scene (its first, when none is named) with its world matrix."""
    scenes = document.scenes or []
    if not scenes:
        roots = [i for i in range(len(document.nodes or [])) if not any(i in (n.children or []) for n in document.nodes)]
    else:
        scene = document.scene if document.scene is not None and 0 <= document.scene < len(scenes) else 0
        roots = list(scenes[scene].nodes or [])
    worlds: dict[int, np.ndarray] = {}
    stack = [(int(index), np.eye(4)) for index in reversed(roots)]
    while stack:
        index, parent = stack.pop()
        if index in worlds or not 0 <= index < len(document.nodes or []):
            continue  # a cycle or a bad index: glTF forbids both
        node = document.nodes[index]
        worlds[index] = parent @ _node_matrix(node)
        stack.extend((int(child), worlds[index]) for child in reversed(node.children or []))
    return worlds


# -- data ----------------------------------------------------------------------------------


class _Reader:
    """Reads accessors and primitives of one document (buffer views decoded once)."""

    def __init__(self, document: GltfDocument, path: Path) -> None:
        self.document = document
        self.path = path
        self._buffers: dict[int, bytes] = {}
        self._views: dict[int, bytes] = {}
        self._worlds = world_matrices(document)
        self._parents = {int(child): number for number, node in enumerate(document.nodes or []) for child in node.children or []}

    def mesh_nodes(self) -> list[tuple[int, np.ndarray]]:
        """The default scene's nodes that hold a mesh, with their world matrices."""
        return [(index, world) for index, world in self._worlds.items() if self.document.nodes[index].mesh is not None]

    def _fail(self, message: str) -> InputFileError:
        return InputFileError(f"{self.path}: {message}")

    def buffer(self, index: int) -> bytes:
        """The bytes of buffer ``index`` (the GLB chunk, a data URI or a file beside the document)."""
        if index not in self._buffers:
            buffers = self.document.buffers or []
            if not 0 <= index < len(buffers):
                raise self._fail(f"buffer {index} does not exist")
            uri = buffers[index].uri
            if uri is None:
                blob = self.document.blob
                if blob is None:
                    raise self._fail(f"buffer {index} has no data (no GLB binary chunk)")
                data = bytes(blob)
            elif uri.startswith("data:"):
                try:
                    data = base64.b64decode(uri.split(",", 1)[1], validate=False)
                except (IndexError, ValueError) as exc:
                    raise self._fail(f"buffer {index} has a malformed data URI") from exc
            elif "://" in uri:
                raise self._fail(f"buffer {index} is at {uri[:80]}; usdface reads only files beside the document")
            else:
                from urllib.parse import unquote

                try:
                    data = (self.path.parent / unquote(uri)).read_bytes()
                except OSError as exc:
                    raise self._fail(f"cannot read buffer file {uri[:200]}: {exc.strerror}") from exc
            self._buffers[index] = data
        return self._buffers[index]

    def view(self, index: int) -> bytes:
        """The bytes of buffer view ``index``, decoded where it is meshopt-compressed."""
        if index not in self._views:
            views = self.document.bufferViews or []
            if not 0 <= index < len(views):
                raise self._fail(f"buffer view {index} does not exist")
            view = views[index]
            compressed = next((view.extensions[name] for name in MESHOPT if view.extensions and name in view.extensions), None)
            if compressed is not None:
                self._views[index] = self._meshopt(index, compressed)
            else:
                data = self.buffer(int(view.buffer))
                start = int(view.byteOffset or 0)
                if start + int(view.byteLength) > len(data):
                    raise self._fail(f"buffer view {index} runs past the end of its buffer (truncated file?)")
                self._views[index] = data[start : start + int(view.byteLength)]
        return self._views[index]

    def _meshopt(self, index: int, extension: dict) -> bytes:
        import meshoptimizer

        try:
            data = self.buffer(int(extension["buffer"]))
            start = int(extension.get("byteOffset", 0))
            encoded = data[start : start + int(extension["byteLength"])]
            count, stride, mode = int(extension["count"]), int(extension["byteStride"]), str(extension["mode"])
            if mode == "ATTRIBUTES":
                decoded = meshoptimizer.decode_vertex_buffer(count, stride, encoded, dtype=np.dtype(f"V{stride}")).view(np.uint8)
            elif mode in ("TRIANGLES", "INDICES"):
                decode = meshoptimizer.decode_index_buffer if mode == "TRIANGLES" else meshoptimizer.decode_index_sequence
                decoded = decode(count, stride, encoded).view(np.uint8)[: count * stride]
            else:
                raise self._fail(f"buffer view {index}: unknown meshopt mode {mode!r}")
            filters = {"OCTAHEDRAL": meshoptimizer.decode_filter_oct, "QUATERNION": meshoptimizer.decode_filter_quat,
                       "EXPONENTIAL": meshoptimizer.decode_filter_exp}
            name = str(extension.get("filter", "NONE"))
            if name in filters:
                decoded = filters[name](decoded, count, stride)
            elif name != "NONE":
                raise self._fail(f"buffer view {index}: unknown meshopt filter {name!r}")
        except (KeyError, TypeError) as exc:
            raise self._fail(f"buffer view {index}: incomplete EXT_meshopt_compression ({exc})") from exc
        except (RuntimeError, ValueError) as exc:
            raise self._fail(f"buffer view {index}: meshopt data cannot be decoded ({exc})") from exc
        return np.ascontiguousarray(decoded).tobytes()

    def accessor(self, index: int) -> np.ndarray:
        """Accessor ``index`` as float64 (count, components), or int64 for integer scalars (indices)."""
        accessors = self.document.accessors or []
        if not 0 <= index < len(accessors):
            raise self._fail(f"accessor {index} does not exist")
        accessor = accessors[index]
        if accessor.type not in COMPONENTS or accessor.componentType not in COMPONENT_TYPES:
            raise self._fail(f"accessor {index} has an unknown type {accessor.type!r}/{accessor.componentType!r}")
        components = COMPONENTS[accessor.type]
        count = int(accessor.count)
        if accessor.bufferView is None:
            values = np.zeros((count, components))
        else:
            values = self._read(int(accessor.bufferView), int(accessor.byteOffset or 0), accessor.componentType, components, count, bool(accessor.normalized))
        if accessor.sparse is not None and int(accessor.sparse.count):
            sparse = accessor.sparse
            where = self._read(int(sparse.indices.bufferView), int(sparse.indices.byteOffset or 0), sparse.indices.componentType, 1, int(sparse.count), False)
            where = where[:, 0].astype(np.int64)
            if where.size and (where.min() < 0 or where.max() >= count):
                raise self._fail(f"accessor {index}: sparse indices outside its {count} elements")
            given = sparse["values"]  # by key: ``values`` is also a dict method
            replaced = self._read(int(given.bufferView), int(given.byteOffset or 0), accessor.componentType, components, int(sparse.count), bool(accessor.normalized))
            values = values.copy()
            values[where] = replaced
        return values

    def _read(self, view_index: int, offset: int, component_type: int, components: int, count: int, normalized: bool) -> np.ndarray:
        dtype: np.dtype[Any] = np.dtype(COMPONENT_TYPES[component_type]).newbyteorder("<")
        view = (self.document.bufferViews or [])[view_index] if 0 <= view_index < len(self.document.bufferViews or []) else None
        data = self.view(view_index)
        element = dtype.itemsize * components
        stride = int(view.byteStride or 0) if view is not None else 0
        stride = stride or element
        if count and offset + stride * (count - 1) + element > len(data):
            raise self._fail(f"buffer view {view_index} is too short for {count} elements (truncated file?)")
        if count == 0:
            return np.zeros((0, components))
        raw = np.lib.stride_tricks.as_strided(
            np.frombuffer(data, dtype=np.uint8, count=len(data) - offset, offset=offset), shape=(count, element), strides=(stride, 1)
        )
        values = np.ascontiguousarray(raw).view(dtype).reshape(count, components)
        if np.issubdtype(dtype, np.floating):
            return values.astype(np.float64)
        if normalized:
            scale = float(np.iinfo(dtype).max)
            return np.maximum(values.astype(np.float64) / scale, -1.0)
        return values.astype(np.float64) if components > 1 else values.astype(np.int64)

    # -- meshes ----------------------------------------------------------------------------

    def node_meshes(self, node_index: int, world: np.ndarray) -> list[ShapedMesh]:
        """The primitives of a node's mesh as head meshes, posed in world space."""
        node = self.document.nodes[node_index]
        meshes = self.document.meshes or []
        if not 0 <= int(node.mesh) < len(meshes):
            raise self._fail(f"node {node_index} names mesh {node.mesh}, which does not exist")
        mesh = meshes[int(node.mesh)]
        names = _target_names(mesh)
        base = node.name or mesh.name or self._ancestor_name(node_index) or f"mesh{node.mesh}"
        result = []
        primitives = mesh.primitives or []
        for number, primitive in enumerate(primitives):
            name = base if len(primitives) == 1 else f"{base}_{number}"
            built = self._primitive(name, primitive, names, node, world)
            if built is not None:
                result.append(built)
        return result

    def _ancestor_name(self, node_index: int) -> str | None:
        """The name of the nearest named node above ``node_index`` (optimisers move meshes into unnamed child nodes)."""
        parents = self._parents
        seen = {node_index}
        while node_index in parents and parents[node_index] not in seen:
            node_index = parents[node_index]
            seen.add(node_index)
            if self.document.nodes[node_index].name:
                return str(self.document.nodes[node_index].name)
        return None

    def _primitive(self, name: str, primitive: GltfObject, names: list[str] | None, node: GltfObject, world: np.ndarray) -> ShapedMesh | None:
        mode = TRIANGLES if primitive.mode is None else int(primitive.mode)
        if mode not in (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN):
            return None  # points and lines are no part of a face
        attributes = _attributes(primitive)
        draco = (primitive.extensions or {}).get(DRACO)
        decoded = self._draco(name, draco) if draco else {}

        def attribute(key: str) -> np.ndarray | None:
            if key in decoded:
                return decoded[key]
            return self.accessor(int(attributes[key])) if key in attributes else None

        points = attribute("POSITION")
        if points is None:
            raise self._fail(f"mesh {name} has no POSITION attribute")
        count = points.shape[0]
        if "indices" in decoded:
            indices = decoded["indices"]
        elif primitive.indices is not None:
            indices = self.accessor(int(primitive.indices)).reshape(-1).astype(np.int64)
        else:
            indices = np.arange(count, dtype=np.int64)
        triangles = _triangles(indices, mode)
        if triangles.size and (triangles.min() < 0 or triangles.max() >= count):
            raise self._fail(f"mesh {name}: indices outside its {count} vertices")
        normals = attribute("NORMAL")
        uvs = attribute("TEXCOORD_0")
        targets = primitive.targets or []
        shapes = []
        for number, target in enumerate(targets):
            offsets = self.accessor(int(target["POSITION"])) if "POSITION" in target else np.zeros((count, 3))
            normal_offsets = self.accessor(int(target["NORMAL"])) if "NORMAL" in target and normals is not None else None
            if offsets.shape != (count, 3):
                raise self._fail(f"mesh {name}: morph target {number} has {offsets.shape[0]} offsets for {count} vertices")
            label = names[number] if names is not None and number < len(names) else f"target{number}"
            shapes.append((label, offsets, normal_offsets))
        pose = self._pose(node, world, attribute, count)
        posed_points = np.einsum("nij,nj->ni", pose[:, :3, :3], points) + pose[:, :3, 3]
        linear = pose[:, :3, :3]
        normal_matrix = np.linalg.inv(linear).transpose(0, 2, 1)
        head_shapes = tuple(
            MeshShape(
                label,
                np.einsum("nij,nj->ni", linear, offsets) * CENTIMETRES_PER_METRE,
                None if normal_offsets is None or normals is None else _turned_normals(normal_matrix, normals, normal_offsets),
            )
            for label, offsets, normal_offsets in shapes
        )
        return ShapedMesh(
            name,
            posed_points * CENTIMETRES_PER_METRE,
            np.full(triangles.shape[0], 3, dtype=np.int64),
            triangles.reshape(-1),
            None if normals is None else _unit(np.einsum("nij,nj->ni", normal_matrix, normals)),
            None if uvs is None else uvs[:, :2] * [1.0, -1.0] + [0.0, 1.0],  # glTF's v runs down, USD's up
            None,
            head_shapes,
            self._look(primitive.material),
        )

    def _look(self, index: int | None) -> PartLook | None:
        """A material's base colour, roughness and opacity (alpha under BLEND, cut at alphaCutoff under MASK)."""
        materials = self.document.materials or []
        if index is None or not 0 <= int(index) < len(materials):
            return None
        material = materials[int(index)]
        pbr = material.pbrMetallicRoughness
        colour = [float(v) for v in (pbr.baseColorFactor if pbr is not None and pbr.baseColorFactor else (1.0, 1.0, 1.0, 1.0))]
        roughness = float(pbr.roughnessFactor) if pbr is not None and pbr.roughnessFactor is not None else 1.0
        alpha = colour[3] if len(colour) > 3 else 1.0
        mode = material.alphaMode or "OPAQUE"
        cutoff = float(material.alphaCutoff) if material.alphaCutoff is not None else 0.5
        opacity = alpha if mode == "BLEND" else (float(alpha >= cutoff) if mode == "MASK" else 1.0)
        if len(colour) < 3:
            raise self._fail(f"material {index}: baseColorFactor has {len(colour)} values, not 4")
        red, green, blue = (min(max(v, 0.0), 1.0) for v in colour[:3])
        return PartLook((red, green, blue), min(max(roughness, 0.0), 1.0), min(max(opacity, 0.0), 1.0))

    def _pose(self, node: GltfObject, world: np.ndarray, attribute: Callable[[str], np.ndarray | None], count: int) -> np.ndarray:
        """Per vertex 4x4 matrices: the node's world matrix, or the skin's bind pose for a skinned mesh."""
        joints = attribute("JOINTS_0") if node.skin is not None else None
        weights = attribute("WEIGHTS_0") if joints is not None else None
        if joints is None or weights is None:
            return np.broadcast_to(world, (count, 4, 4))
        skins = self.document.skins or []
        if not 0 <= int(node.skin) < len(skins):
            raise self._fail(f"node {node.name or ''} names skin {node.skin}, which does not exist")
        skin = skins[int(node.skin)]
        joint_nodes = [int(j) for j in skin.joints or []]
        if skin.inverseBindMatrices is not None:
            inverse_bind = self.accessor(int(skin.inverseBindMatrices)).reshape(-1, 4, 4).transpose(0, 2, 1)
        else:
            inverse_bind = np.broadcast_to(np.eye(4), (len(joint_nodes), 4, 4))
        if inverse_bind.shape[0] != len(joint_nodes):
            raise self._fail(f"skin {node.skin}: {inverse_bind.shape[0]} inverse bind matrices for {len(joint_nodes)} joints")
        joint_matrices = np.stack([self._worlds.get(j, np.eye(4)) for j in joint_nodes]) @ inverse_bind if joint_nodes else np.eye(4)[None]
        influence = joints.astype(np.int64)
        if influence.size and (influence.min() < 0 or influence.max() >= len(joint_nodes)):
            raise self._fail(f"skin {node.skin}: joint indices outside its {len(joint_nodes)} joints")
        total = weights.sum(axis=1, keepdims=True)
        weights = np.divide(weights, total, out=np.zeros_like(weights), where=total > 0)
        pose = np.einsum("nk,nkij->nij", weights, joint_matrices[influence])
        unweighted = total[:, 0] <= 0
        pose[unweighted] = world
        return pose

    def _draco(self, name: str, extension: dict) -> dict[str, np.ndarray]:
        """A Draco-compressed primitive's attributes and indices."""
        import DracoPy

        try:
            data = self.view(int(extension["bufferView"]))
            decoded = DracoPy.decode(data)
            result: dict[str, np.ndarray] = {"indices": np.asarray(decoded.faces, dtype=np.int64).reshape(-1)}
            for key, unique_id in dict(extension.get("attributes", {})).items():
                found = decoded.get_attribute_by_unique_id(int(unique_id))
                if found is None:
                    raise self._fail(f"mesh {name}: the Draco data has no attribute {unique_id} for {key}")
                values = np.asarray(found["data"], dtype=np.float64)
                result[key] = values.reshape(values.shape[0], -1)
        except (KeyError, TypeError) as exc:
            raise self._fail(f"mesh {name}: incomplete KHR_draco_mesh_compression ({exc})") from exc
        except (RuntimeError, ValueError, DracoPy.FileTypeException) as exc:
            raise self._fail(f"mesh {name}: its Draco data cannot be decoded ({exc})") from exc
        return result


def _attributes(primitive: GltfObject) -> dict[str, int]:
    attributes = primitive.attributes if isinstance(primitive.attributes, dict) else {}
    return {str(key): int(value) for key, value in attributes.items() if value is not None}


def _target_names(mesh: GltfObject) -> list[str] | None:
    """``extras.targetNames`` of the mesh (or of its first primitive), when a list of strings."""
    for holder in (mesh, *(mesh.primitives or [])[:1]):
        extras = holder.extras if isinstance(holder.extras, dict) else {}
        names = extras.get("targetNames")
        if isinstance(names, list) and all(isinstance(name, str) for name in names):
            return names
    return None


def _triangles(indices: np.ndarray, mode: int) -> np.ndarray:
    """(t, 3) triangles of a triangle list, strip or fan, degenerate ones left out."""
    if mode == TRIANGLES:
        triangles = indices[: indices.size - indices.size % 3].reshape(-1, 3)
    elif indices.size < 3:
        triangles = np.zeros((0, 3), dtype=np.int64)
    elif mode == TRIANGLE_STRIP:
        k = np.arange(indices.size - 2)
        even = k % 2 == 0
        triangles = np.stack([indices[k], np.where(even, indices[k + 1], indices[k + 2]), np.where(even, indices[k + 2], indices[k + 1])], axis=1)
    else:
        k = np.arange(1, indices.size - 1)
        triangles = np.stack([np.full(k.size, indices[0]), indices[k], indices[k + 1]], axis=1)
    keep = (triangles[:, 0] != triangles[:, 1]) & (triangles[:, 1] != triangles[:, 2]) & (triangles[:, 0] != triangles[:, 2])
    return triangles[keep]


def _unit(vectors: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(vectors, axis=1, keepdims=True)
    return np.divide(vectors, length, out=np.zeros_like(vectors), where=length > 0)


def _turned_normals(normal_matrix: np.ndarray, normals: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    """A target's normal deltas in world space: the world normal of (normal + delta) minus the world rest normal."""
    rest = _unit(np.einsum("nij,nj->ni", normal_matrix, normals))
    moved = _unit(np.einsum("nij,nj->ni", normal_matrix, normals + deltas))
    return moved - rest
