"""``usdface studio``: the Viseme Track editor in the browser."""

from __future__ import annotations

from pathlib import Path

import typer


def studio(
    shots: list[Path] = typer.Argument(..., help="The shot.usda (or its folder); several shots (one per voice) open as tracks of one timeline."),
    port: int = typer.Option(0, "--port", min=0, max=65535, help="Port to listen on (0: a free one)."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on; anything but loopback lets other machines in."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Print the URL only; do not open a browser."),
) -> None:
    """Open SHOTS in the browser: timeline, edits, the dialogue and the face in real time (Ctrl+C stops)."""
    from ..studio import Studio, serve

    def ready(studio: Studio) -> None:
        for line in studio.ready_lines():
            typer.echo(line)
        typer.echo("press Ctrl+C to stop", err=True)

    serve(shots, host=host, port=port, open_browser=not no_browser, on_ready=ready)
