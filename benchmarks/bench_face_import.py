"""Face import: heads with their own shapes (glTF, compressed glTF, USD) read as face assets, against trimesh reading the mesh alone, and how exactly their shapes come through."""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

from usdface.face import builtin_face, import_ict, write_face_asset
from usdface.face.asset_compare import shape_mismatch
from usdface.face.head_import import import_head
from usdface.interchange.gltf import export_glb
from usdface.visemes.recipes import arkit_name

from .harness import Row, best_time

REPO = Path(__file__).resolve().parent.parent
ICT_DIR = REPO.parent / "shared" / "assets" / "ict-facekit" / "FaceXModel"
NODE_BIN = REPO / "tests" / "node" / "node_modules" / ".bin"
#: The compressed copies: (label, npm tool, its arguments around the input and output).
COMPRESSIONS = (
    ("gltfpack -c -noq (meshopt)", "gltfpack", ["-kn", "-noq", "-c"]),
    ("gltfpack -cc (meshopt, quantised)", "gltfpack", ["-kn", "-cc"]),
    ("gltf-transform draco", "gltf-transform", ["draco"]),
)


def run(quick: bool) -> list[Row]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        sources = [("built-in head", builtin_face(0))]
        if (ICT_DIR / "generic_neutral_mesh.obj").is_file():
            sources.append(("ICT-FaceKit head", import_ict(ICT_DIR)))
        for number, (label, model) in enumerate(sources):
            source = write_face_asset(model, folder / f"{model.name}.usdc")
            channels = {name: arkit_name(name) for name in model.target_names}
            glb = export_glb(source, folder / f"{model.name}.glb", animation=False)
            heads = [(f"{label}, usdface glTF export", glb), (f"{label}, USD asset", source)]
            if not quick and number == 0:  # the built-in head, compressed
                for name, tool, arguments in COMPRESSIONS:
                    packed = _compressed(glb, folder / f"{model.name}-{tool}-{len(heads)}.glb", tool, arguments)
                    if packed is not None:
                        heads.append((f"{label}, {name}", packed))
            for case, head in heads:
                rows.append(_row(case, head, source, channels, folder))
    return rows


def _compressed(glb: Path, packed: Path, tool: str, arguments: list[str]) -> Path | None:
    command = NODE_BIN / tool
    if not command.is_file():
        return None  # make setup installs the npm tools
    arguments = ["-i", str(glb), "-o", str(packed), *arguments] if tool == "gltfpack" else [*arguments, str(glb), str(packed)]
    subprocess.run([str(command), *arguments], check=True, capture_output=True, timeout=600)
    return packed


def _row(case: str, head: Path, source: Path, channels: dict[str, str], folder: Path) -> Row:
    import trimesh

    ours = best_time(lambda: import_head(head), repeat=3)
    model = import_head(head)
    asset = write_face_asset(model, folder / f"{head.stem}-imported.usdc")
    mismatch = shape_mismatch(source, asset, channels)
    metrics = {"file_mb": head.stat().st_size / 1e6, "shapes": float(len(model.targets)), "import_s": ours, "worst_point_error_per_head_size": mismatch}
    ratios = {}
    if head.suffix == ".glb" and "meshopt" not in case and "draco" not in case:  # trimesh reads neither compression
        mesh_only = best_time(lambda: trimesh.load(head, force="mesh", process=False), repeat=3)
        metrics["trimesh_mesh_only_s"] = mesh_only
        ratios["import/trimesh mesh only"] = ours / mesh_only
    return Row("face_import", case, metrics=metrics, ratios=ratios, note="every shape read; trimesh reads the geometry without morph targets")
