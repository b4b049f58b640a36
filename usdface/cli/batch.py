"""``usdface batch``: one shot per row of a manifest CSV, resumable, with progress."""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import typer

from . import params


@contextlib.contextmanager
def _reporter(jsonl: bool, bar: bool) -> Iterator[tuple]:
    """(on_start, on_result) callbacks: a rich progress bar on stderr and/or JSON lines on stdout."""
    from ..batch import RowResult

    progress = task = None
    failed = 0

    def on_start(total: int) -> None:
        nonlocal progress, task
        if jsonl:
            _emit({"event": "start", "rows": total})
        if bar:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            progress = Progress(
                TextColumn("[bold]batch"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[failed]}"),
                TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=Console(stderr=True),
            )
            progress.start()
            task = progress.add_task("batch", total=total, failed="")

    def on_result(result: RowResult) -> None:
        nonlocal failed
        if jsonl:
            _emit({"event": "row", "row": result.index, "name": result.name, "kind": result.kind, "status": result.status,
                   "shot": result.shot, "audio_seconds": round(result.audio_seconds, 4), "wall_seconds": round(result.wall_seconds, 4),
                   "error": result.error})
        if result.status == "failed":
            failed += 1
            typer.echo(f"usdface: row {result.index} ({result.name}) failed: {result.error}", err=True)
        if progress is not None and task is not None:  # on_start sets both
            progress.update(task, advance=1, failed=f"{failed} failed" if failed else "")

    try:
        yield on_start, on_result
    finally:
        if progress is not None:
            progress.stop()


def _emit(record: dict) -> None:
    sys.stdout.write(json.dumps(record) + "\n")
    sys.stdout.flush()


def batch(
    manifest: Path = typer.Argument(..., help="CSV with columns name, text or audio, transcript, and optional per-row options (language and lexicon among them)."),
    out: Path = typer.Option(..., "-o", "--out", callback=params.output_folder, help="Folder for one shot folder per row and batch_summary.csv."),
    workers: int = typer.Option(max(1, min(4, os.cpu_count() or 1)), "--workers", help="Worker processes (each keeps the acoustic model loaded)."),
    scheduler: str | None = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://host:8786) to run rows on a cluster."),
    force: bool = typer.Option(False, "--force", help="Redo rows whose shot is up to date."),
    jsonl: bool = typer.Option(False, "--jsonl", help="Print one JSON object per finished row (and a summary) on stdout."),
    language: str | None = typer.Option(None, "--language", help="The language of rows whose 'language' cell is empty: an espeak-ng language code (fr, de, ru, ...; see 'usdface languages'). Default: each row's voice's language, else English."),
    lexicon: Path | None = typer.Option(None, "--lexicon", help="Pronunciation lexicon (CMU dictionary lines; see 'usdface lexicon') of rows whose 'lexicon' cell is empty; a changed lexicon makes its rows run again."),
) -> None:
    """Make a shot for every row of MANIFEST under OUT; rows already done are skipped, failed rows are reported."""
    from ..batch import BatchError, run_batch

    if language is not None:
        language = params.language_code(language)

    with _reporter(jsonl, sys.stderr.isatty() and not jsonl) as (on_start, on_result):
        result = run_batch(manifest, out, workers=workers, scheduler=scheduler, force=force, on_result=on_result, on_start=on_start,
                           language=language, lexicon=lexicon)
    audio = sum(r.audio_seconds for r in result.rows if r.status == "done")
    if jsonl:
        _emit({"event": "summary", **result.counts, "audio_seconds": round(audio, 3), "wall_seconds": round(result.wall_seconds, 3), "summary": str(result.summary)})
    else:
        typer.echo(f"{result.counts['done']} done, {result.counts['skipped']} up to date, {result.counts['failed']} failed; {result.summary}")
    if result.failed:
        raise BatchError(f"{len(result.failed)} of {len(result.rows)} row(s) failed; see {result.summary}")
