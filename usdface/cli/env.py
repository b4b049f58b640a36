"""``usdface env``: what a shell or usdview needs to see the usdface schema."""

from __future__ import annotations

import typer

from .. import schema


def env(
    check: bool = typer.Option(False, "--check", help="Also report the Mitsuba variants usable here."),
) -> None:
    """Print the PXR_PLUGINPATH_NAME line for usdview and other USD tools.

    Use it as: eval "$(usdface env)"
    """
    typer.echo(schema.plugin_path_line())
    if check:
        from .. import mitsuba_setup

        library = mitsuba_setup.configure_llvm()
        typer.echo(f"# libLLVM: {library.path if library else 'none (llvm variants unavailable)'}")
        typer.echo(f"# mitsuba variants usable here: {', '.join(mitsuba_setup.available_variants())}")
