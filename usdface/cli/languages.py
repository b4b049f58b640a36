"""``usdface languages``: every language espeak-ng speaks and what usdface does with it."""

from __future__ import annotations

import json

import typer

from .. import languages as _registry

COLUMNS = ("code", "name", "script", "speak", "sync with transcript", "sync without")


def _row(entry: _registry.Language) -> dict[str, str | bool | None]:
    return {
        "code": entry.code,
        "name": entry.name,
        "voice": entry.voice,
        "script": entry.script,
        "rtl": entry.rtl,
        "english": entry.english,
        "speak": "yes" if entry.speaks else "no",
        "left_out": entry.left_out,
        "sync with transcript": entry.sync_transcript,
        "sync without": entry.sync_audio,
        "sample": entry.sample,
    }


def languages(
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list of objects (code, name, voice, script, rtl, ...)."),
) -> None:
    """List every language espeak-ng speaks: its code (for --language), name and script, and what works for it."""
    rows = [_row(entry) for entry in _registry.languages()]
    if as_json:
        typer.echo(json.dumps(rows, ensure_ascii=False, indent=2))
        return
    widths = [max(len(column), *(len(str(row[column])) for row in rows)) for column in COLUMNS]
    typer.echo("  ".join(column.ljust(width) for column, width in zip(COLUMNS, widths, strict=True)).rstrip())
    for row in rows:
        typer.echo("  ".join(str(row[column]).ljust(width) for column, width in zip(COLUMNS, widths, strict=True)).rstrip())
    left_out = [row for row in rows if row["left_out"]]
    for row in left_out:
        typer.echo(f"left out of speak: {row['code']}: {row['left_out']}")
    typer.echo(f"{len(rows)} languages; English is {_registry.DEFAULT_LANGUAGE} unless --language says otherwise.")
