"""``usdface render``: review renders of a shot (EXR frames, previews, contact sheet, movie)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import typer

from ..errors import RenderError, RenderSettingsError

_RESOLUTION = re.compile(r"^(\d+)[xX](\d+)$")


def parse_resolution(text: str) -> tuple[int, int]:
    """``'1920x1080'`` -> ``(1920, 1080)``.

    >>> parse_resolution("128x96")
    (128, 96)
    """
    match = _RESOLUTION.match(text.strip())
    if not match:
        raise RenderSettingsError(f"resolution must look like 1920x1080, got {text!r}")
    return int(match.group(1)), int(match.group(2))


def render(
    shot: Path = typer.Argument(..., help="The shot (shot.usda or its folder) or any stage with a SkelRoot with blend shapes."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder for <shot>.####.exr and the review outputs."),
    frames: str = typer.Option("all", "--frames", help="Frames to render: all, 12, 1-120 or 1,5,9-12."),
    res: str = typer.Option("1920x1080", "--res", help="Resolution WIDTHxHEIGHT."),
    spp: int = typer.Option(64, "--spp", help="Samples per pixel of the beauty pass."),
    aov_spp: int = typer.Option(4, "--aov-spp", help="Samples per pixel of the albedo/normal/depth pass."),
    camera: str | None = typer.Option(None, "--camera", help="Camera preset: front, three-quarter or mouth (default: mouth with --contact-sheet, else front; a UsdGeom.Camera in the stage wins)."),
    variant: str | None = typer.Option(None, "--variant", help="Force a Mitsuba variant (cuda_ad_rgb, llvm_ad_rgb, scalar_rgb)."),
    workers: int = typer.Option(1, "--workers", help="Local render threads, each with its own scene."),
    scheduler: str | None = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://host:8786) to render on a cluster."),
    movie: bool = typer.Option(False, "--movie", help="Also write <shot>.mp4 with the dialogue audio."),
    captions: bool = typer.Option(False, "--captions", help="Burn the words into the movie as captions (with --movie)."),
    contact_sheet: bool = typer.Option(False, "--contact-sheet", help="Also write <shot>.contact_sheet.png."),
    previews: bool = typer.Option(False, "--previews", help="Also write display-referred PNGs under preview/."),
    denoise: bool = typer.Option(True, "--denoise/--no-denoise", help="Add a denoised beauty (Intel OIDN, when pyoidn is installed)."),
    force: bool = typer.Option(False, "--force", help="Render frames again even when their EXR exists and reads back."),
    look: str = typer.Option("default", "--look", help="Material look: a shipped name or a TOML file."),
    rig: str = typer.Option("studio", "--rig", help="Light rig: studio, environment or a TOML file (UsdLux lights in the stage win)."),
    transform: str = typer.Option("aces", "--view", help="Preview transform: aces (OpenColorIO ACES 2.0 SDR) or srgb (plain)."),
    retries: int = typer.Option(1, "--retries", help="How often a failed frame is tried again."),
) -> None:
    """Render SHOT's frames to OUT/<shot>.####.exr (RGBA + AOVs), skipping frames already done."""
    from ..render import render as run

    if captions and not movie:
        raise RenderSettingsError("--captions burns the words into the movie: add --movie")

    result = run(
        shot / "shot.usda" if shot.is_dir() else shot,
        out,
        frames=frames,
        resolution=parse_resolution(res),
        spp=spp,
        aov_spp=aov_spp,
        camera=camera,
        variant=variant,
        workers=workers,
        scheduler=scheduler,
        movie=movie,
        contact_sheet=contact_sheet,
        denoise=denoise,
        force=force,
        previews=previews,
        look=look,
        rig=rig,
        retries=retries,
        progress=sys.stderr.isatty(),
        transform=transform,
    )
    if captions and result.movie is not None:
        from ..interchange.captions import shot_captions, to_srt
        from ..render.movie import burn_captions
        from ..usd.layers import open_stage

        fps = open_stage(shot).GetTimeCodesPerSecond()
        burn_captions(result.movie, to_srt(shot_captions(shot)), min(result.exrs) / fps)
    typer.echo(f"rendered {len(result.rendered)} frame(s), skipped {len(result.skipped)} already done, into {result.out_dir}")
    for extra in (result.contact_sheet, result.movie):
        if extra is not None:
            typer.echo(str(extra))
    if result.failures:
        listing = "; ".join(f"frame {f.frame}: {f.error}" for f in result.failures)
        raise RenderError(f"{len(result.failures)} frame(s) failed: {listing}")
