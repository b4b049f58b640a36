"""``usdface studio``: the Viseme Track editor in the browser."""

from __future__ import annotations

from pathlib import Path

import typer


def studio(
    shot: Path = typer.Argument(..., help="The shot.usda (or its folder)."),
    port: int = typer.Option(0, "--port", min=0, max=65535, help="Port to listen on (0: a free one)."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on; anything but loopback lets other machines in."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Print the URL only; do not open a browser."),
) -> None:
    """Open SHOT in the browser: timeline, edits, the dialogue and the face in real time (Ctrl+C stops)."""
    from ..studio import serve

    def ready(url: str) -> None:
        typer.echo(f"usdface studio: {url}")
        typer.echo("press Ctrl+C to stop", err=True)

    serve(shot, host=host, port=port, open_browser=not no_browser, on_ready=ready)
