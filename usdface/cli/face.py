"""``usdface face``: write the built-in face, an ICT-FaceKit face, a head with its own shapes or an adapted head as a USD asset, and describe assets."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from ..errors import FaceModelError

face_app = typer.Typer(help="Face assets: the built-in head, ICT-FaceKit import, heads with their own shapes, adapting a head of any topology, asset info.", no_args_is_help=True)


def _parse_pca(text: str) -> list[float]:
    try:
        return [float(item) for item in text.split(",") if item.strip()]
    except ValueError as exc:
        raise FaceModelError(f"--pca takes comma-separated numbers, got {text!r}") from exc


@face_app.command("builtin")
def builtin(
    output: Path = typer.Option(..., "--output", "-o", help="Face asset to write (.usda, .usdc or .usd)."),
    variant: int = typer.Option(0, "--variant", help="0 = the generic head, 1.. = specific heads."),
    modifier: float = typer.Option(1.0, "--modifier", min=0.0, max=1.0, help="Articulation modifier M of eq. 7.3 (scales every target), 0..1."),
) -> None:
    """Write the built-in procedural face (16 fd16 visemes, blink, browRaise, smileClosed)."""
    from ..face import builtin_face, write_face_asset
    from .params import usd_output_file

    path = write_face_asset(builtin_face(variant), usd_output_file(output, "'--output' / '-o'"), modifier=modifier)
    typer.echo(str(path))


@face_app.command("import-ict")
def import_ict(
    directory: Path = typer.Argument(..., help="The ICT-FaceKit FaceXModel folder."),
    output: Path = typer.Option(..., "--output", "-o", help="Face asset to write (.usda, .usdc or .usd)."),
    identity: int | None = typer.Option(None, "--identity", help="Use identityKKK.obj as the specific head."),
    pca: str | None = typer.Option(None, "--pca", help="Comma-separated PCA coefficients c1,c2,... over the identity shapes."),
    modifier: float = typer.Option(1.0, "--modifier", help="Articulation modifier M of eq. 7.3."),
    visemes: str = typer.Option("arkit", "--visemes", help="arkit: the 53 ARKit shapes only; blendshapes: add fd16 viseme and expression shapes."),
) -> None:
    """Import an ICT-FaceKit model (generic, an identity or a PCA head) as a face asset."""
    from ..face import import_ict as read_ict
    from ..face import write_face_asset
    from .params import usd_output_file

    output = usd_output_file(output, "'--output' / '-o'")
    model = read_ict(directory, identity=identity, pca=_parse_pca(pca) if pca is not None else None, visemes=visemes)
    typer.echo(str(write_face_asset(model, output, modifier=modifier)))


def _parse_names(pairs: list[str]) -> dict[str, str]:
    names = {}
    for pair in pairs:
        source, equals, target = pair.partition("=")
        if not equals or not source:
            raise FaceModelError(f"--names takes SOURCE=NAME (NAME an ARKit name, SET:VISEME, a new name, or empty to leave it out); got {pair!r}")
        names[source] = target
    return names


@face_app.command("import")
def import_head(
    head: Path = typer.Argument(..., help="A head with its own shapes: glTF/GLB (.glb, .gltf) or USD (.usd, .usda, .usdc, .usdz)."),
    output: Path = typer.Option(..., "--output", "-o", help="Face asset to write (.usda, .usdc or .usd)."),
    names: list[str] = typer.Option([], "--names", help="SOURCE=NAME: read the shape SOURCE as NAME (an ARKit name, SET:VISEME, another name, or empty to leave it out). Repeat for more."),
    modifier: float = typer.Option(1.0, "--modifier", min=0.0, max=1.0, help="Articulation modifier M of eq. 7.3 (scales every shape), 0..1."),
) -> None:
    """Import a head that brings its own shapes (ARKit morph targets, or a viseme set's) as a face asset, with no adaptation.

    Prints the asset's path; what was recognised goes to standard error
    (``usdface face info`` shows it again).
    """
    from ..face import write_face_asset
    from ..face.head_import import import_head as read_head
    from .params import usd_output_file

    output = usd_output_file(output, "'--output' / '-o'")
    model = read_head(head, _parse_names(names))
    written = write_face_asset(model, output, modifier=modifier)
    for line in _import_lines(dict(model.metadata)):
        typer.echo(line, err=True)
    typer.echo(str(written))


def _import_lines(metadata: dict) -> list[str]:
    """What an import recognised and left out, from a face's metadata; empty for faces not imported."""
    if "recognisedShapes" not in metadata:
        return []
    import textwrap

    recognised = json.loads(metadata["recognisedShapes"])
    renamed = json.loads(metadata.get("shapes", "{}"))
    ignored = json.loads(metadata.get("ignoredShapes", "[]"))

    def listed(title: str, names: list[str]) -> list[str]:
        return textwrap.wrap(f"{title}: {' '.join(names) or 'none'}", width=100, initial_indent="  ", subsequent_indent="      ")

    lines = [f"imported from {metadata.get('source', '?')}"]
    arkit = recognised.get("arkit", [])
    lines += listed(f"ARKit shapes ({len(arkit)}){', driving the visemes through the ARKit recipes' if arkit else ''}", arkit)
    if metadata.get("visemeSet"):
        visemes = recognised.get("viseme", [])
        lines += listed(f"{metadata['visemeSet']} visemes ({len(visemes)}), driven directly", visemes)
    expressions = recognised.get("expression", [])
    if expressions:
        lines += listed(f"expression shapes ({len(expressions)}), for expression keys", expressions)
    pairs = [f"{source} -> {name}" for name, source in renamed.items()]
    if pairs:
        more = f" ... ({len(pairs)} in all)" if len(pairs) > 6 else ""
        lines += textwrap.wrap(f"renamed: {', '.join(pairs[:6])}{more}", width=100, initial_indent="  ", subsequent_indent="      ")
    lines += [f"  left out: {source} ({reason})" for source, reason in ignored]
    return lines


@face_app.command("info")
def info(
    asset: Path = typer.Argument(..., help="A face asset (or any stage holding a face SkelRoot)."),
    output_format: str = typer.Option("text", "--format", help="text or json."),
) -> None:
    """Describe a face asset: its parts, targets and vertex counts."""
    from ..face.asset_info import describe_face_asset
    from ..usd.layers import open_stage

    if output_format not in ("text", "json"):
        raise FaceModelError(f"--format must be text or json, got {output_format!r}")
    summary = describe_face_asset(open_stage(asset))
    if output_format == "json":
        typer.echo(json.dumps(summary, indent=2))
        return
    typer.echo(f"{asset}: face {summary['root']}, {summary['points']} points, {summary['faces']} faces, "
               f"up {summary['up_axis']}, {summary['meters_per_unit']} m/unit")
    typer.echo("parts:")
    for mesh in summary["meshes"]:
        typer.echo(f"  {mesh['path']:<32} {mesh['part']:<7} {mesh['points']:>7} points {mesh['faces']:>7} faces {mesh['blend_shapes']:>3} shapes")
    typer.echo(f"targets ({len(summary['targets'])}):")
    for name, paths in summary["targets"].items():
        typer.echo(f"  {name:<20} on {len(paths)} mesh(es): {', '.join(path.rsplit('/', 1)[-1] for path in paths)}")
    for line in _import_lines(summary["layer_data"]):
        typer.echo(line)


@face_app.command("adapt")
def adapt(
    head: Path = typer.Argument(..., help="The head mesh: OBJ, glTF/GLB, USD, PLY or STL, any topology, scale and orientation."),
    output: Path = typer.Option(..., "--output", "-o", help="Face asset to write (.usda, .usdc or .usd)."),
    source: str = typer.Option("builtin", "--source", help="Whose targets to adapt: builtin (16 visemes, blink, brows, smile) or ict (53 ARKit shapes)."),
    landmarks: str = typer.Option(..., "--landmarks", help="JSON file of named landmarks on the head (see docs/ADAPT.md), or 'auto': found by a face detector on renders of the head."),
    ict_dir: Path | None = typer.Option(None, "--ict-dir", help="The ICT-FaceKit FaceXModel folder (with --source ict)."),
    units: float | None = typer.Option(None, "--units", help="Centimetres per unit of the head file, when the file does not say (default: guessed from its size)."),
    modifier: float = typer.Option(1.0, "--modifier", help="Articulation modifier M of eq. 7.3 (scales every target)."),
    overlap: str = typer.Option("source", "--overlap", help="How far closed lips may press past each other: 'source', as far as the source's own shape does on its head, or 'none'."),
) -> None:
    """Adapt the source face's targets onto a head of any topology and write it as a face asset.

    Prints the asset's path; what the closure step measured and corrected
    (lip gaps, lids) goes to standard error.
    """
    from ..face import write_face_asset
    from ..face.adapt import AUTO
    from ..face.adapt import adapt as adapt_head
    from .params import usd_output_file

    output = usd_output_file(output, "'--output' / '-o'")
    if landmarks == AUTO:
        from ..render.landmarks import auto_landmarks

        model = adapt_head(head, source, auto_landmarks, ict_dir=ict_dir, units=units, overlap=overlap)
    else:
        model = adapt_head(head, source, Path(landmarks), ict_dir=ict_dir, units=units, overlap=overlap)
    written = write_face_asset(model, output, modifier=modifier)
    closure = model.metadata.get("adaptClosure")
    if closure:
        typer.echo(f"closure: {closure}", err=True)
    typer.echo(str(written))


@face_app.command("fit-photo")
def fit_photo(
    front: Path = typer.Argument(..., help="A front photograph of the face (JPEG, PNG or any image OpenImageIO reads)."),
    profile: Path | None = typer.Argument(None, help="Optionally a profile (side) photograph of the same head, same camera."),
    output: Path = typer.Option(..., "--output", "-o", help="Face asset to write (.usda, .usdc or .usd)."),
    model: str = typer.Option("ict", "--model", help="The identity model to fit: ict (ICT-FaceKit)."),
    ict_dir: Path | None = typer.Option(None, "--ict-dir", help="The ICT-FaceKit FaceXModel folder (default: $USDFACE_ICT_DIR)."),
    fov: float | None = typer.Option(None, "--fov", help="The camera's vertical field of view in degrees, when known (default: estimated)."),
    outline: str = typer.Option("head", "--outline", help="Front outline matched: head (top of the head to the chin), face (brows to chin, for hair) or none."),
    visemes: str = typer.Option("arkit", "--visemes", help="arkit: the 53 ARKit shapes only; blendshapes: add fd16 viseme and expression shapes."),
    modifier: float = typer.Option(1.0, "--modifier", help="Articulation modifier M of eq. 7.3."),
) -> None:
    """Fit a head to photographs (detected landmarks and outlines) and write it with its expression shapes."""
    from ..face import write_face_asset
    from ..face.photofit import fit_photo as fit
    from ..render.photofit_embedding import landmark_model
    from .params import usd_output_file

    output = usd_output_file(output, "'--output' / '-o'")
    result = fit(front, profile, model=model, ict_dir=ict_dir, fov=fov, outline=outline, visemes=visemes, landmark_model=landmark_model)
    path = write_face_asset(result.model, output, modifier=modifier)
    for note in result.notes:
        typer.echo(f"note: {note}", err=True)
    residuals = ", ".join(f"{name} {value:.2f} px" for name, value in result.residuals_px.items())
    typer.echo(f"fitted in {result.seconds:.1f} s (field of view {result.cameras[0].fov:.1f}°; RMS residuals {residuals})", err=True)
    typer.echo(str(path))
