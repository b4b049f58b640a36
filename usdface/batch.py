"""Batches of dialogue lines: a manifest CSV in, one shot per row, resumable, with progress.

The manifest has a header row. Each row is one line of dialogue:

- ``name`` (required): the shot folder under the output folder (letters,
  digits, ``_ - .``; unique);
- ``text``: a line to synthesise (``speak``), or ``audio``: a recording to
  align (``sync``; relative paths are relative to the manifest), with an
  optional ``transcript`` (without one, phones are recognised);
- optional per-row options: ``face``, ``fps``, ``visemes``, ``reduction``,
  ``interp``, ``modifier``, ``seed``, ``expressions``, ``engine``, ``voice``,
  ``language`` (an espeak-ng language code: ``fr``, ``de``, ``ru`` ...; see
  :func:`usdface.languages.language`), ``lexicon`` (a pronunciation lexicon
  file, :mod:`usdface.speech.lexicon`, relative to the manifest) (empty
  cells take the batch's defaults; a row without a language takes the
  batch's, else its voice's, else English).

A row whose shot is up to date is skipped: its folder holds the shot and a
``.usdface-batch.json`` stamp naming the row's inputs (the row's cells, the
recording's size and modification time, the lexicon's contents, the usdface version), written only
after the shot is complete. So a batch that was killed redoes only the rows
that had not finished. A failing row is reported and the others go on.

Rows run in worker processes (:class:`~concurrent.futures.ProcessPoolExecutor`)
forked from the batch's process once it has imported what a row runs and
loaded the acoustic model, so they start warm and stay warm between rows;
each scores on one thread, since the workers already share out the CPUs. A
Dask scheduler address runs them on a cluster instead (each worker warms
itself on its first row). The built-in face is put once into
``<out>/faces/`` (copied from the user cache) and shared by the shots that use it. Each finished row is
reported to a callback (the CLI's progress bar and ``--jsonl`` lines), and
``<out>/batch_summary.csv`` lists every row's outcome.
"""

from __future__ import annotations

import csv
import hashlib
import importlib
import json
import logging
import os
import re
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

from . import __version__
from .cluster import dask_client
from .errors import InputFileError, OutputError, UsdFaceError
from .fileio import atomic_open, atomic_write_text

log = logging.getLogger(__name__)

STAMP = ".usdface-batch.json"
SUMMARY = "batch_summary.csv"
FACES = "faces"
NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
OPTION_COLUMNS = ("face", "fps", "visemes", "reduction", "interp", "modifier", "seed", "expressions", "engine", "voice", "language",
                  "lexicon")
COLUMNS = ("name", "text", "audio", "transcript", *OPTION_COLUMNS)
SUMMARY_COLUMNS = ("row", "name", "kind", "status", "shot", "audio_seconds", "wall_seconds", "error")
#: The modules a row's shot is made with (imported lazily by the pipeline), imported before the workers fork.
ROW_MODULES = ("usdface.pipeline", "usdface.speech.dialogue", "usdface.speech.align", "usdface.speech.synthesis", "usdface.usd.bake",
               "usdface.usd.track_prims", "usdface.visemes", "usdface.expressions", "numpy.fft", "numpy.random")


class BatchError(UsdFaceError):
    """A batch manifest is malformed, or rows of a batch failed."""


@dataclass(frozen=True)
class BatchRow:
    """One manifest row, resolved: what to make and where."""

    index: int  # 1-based data row number
    name: str
    kind: str  # "speak" or "sync"
    text: str
    audio: str  # absolute path, for sync rows
    transcript: str | None
    options: tuple[tuple[str, str], ...]  # the non-empty option cells
    out_dir: str

    def key(self) -> str:
        """What the row's shot depends on, hashed: changes when any input changes."""
        audio = ""
        if self.audio:
            try:
                stat = os.stat(self.audio)
                audio = f"{self.audio}:{stat.st_size}:{stat.st_mtime_ns}"
            except OSError:
                audio = self.audio
        lexicon = dict(self.options).get("lexicon")
        document = json.dumps([__version__, self.kind, self.text, audio, self.transcript, list(self.options),
                               _contents_digest(lexicon) if lexicon else ""])
        return hashlib.sha256(document.encode()).hexdigest()


def _contents_digest(path: str) -> str:
    """The SHA-256 of a file's bytes (of its absence, when it cannot be read), so a changed lexicon makes the row run again."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "unreadable"


@dataclass(frozen=True)
class RowResult:
    """How one row went."""

    index: int
    name: str
    kind: str
    status: str  # "done", "skipped" or "failed"
    shot: str = ""
    audio_seconds: float = 0.0
    wall_seconds: float = 0.0
    error: str = ""


@dataclass(frozen=True)
class BatchResult:
    """Every row's outcome, in manifest order, and where the summary is."""

    rows: tuple[RowResult, ...]
    summary: Path
    wall_seconds: float
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def failed(self) -> list[RowResult]:
        return [r for r in self.rows if r.status == "failed"]


def read_manifest(manifest: str | os.PathLike[str], out_dir: str | os.PathLike[str], language: str | None = None,
                  lexicon: str | os.PathLike[str] | None = None) -> list[BatchRow]:
    """The rows of ``manifest`` (errors name the row and column).

    ``language`` and ``lexicon`` (a lexicon file) are those of the rows
    whose cell is empty; a row's own lexicon is relative to the manifest.
    """
    path = Path(manifest)
    if not path.is_file():
        raise InputFileError(f"no manifest at {path}")
    if lexicon is not None and not Path(lexicon).is_file():
        raise InputFileError(f"no lexicon file {lexicon}")
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            reader = csv.DictReader(handle)
            header = [c.strip() for c in (reader.fieldnames or [])]
            records = list(reader)
    except (csv.Error, UnicodeDecodeError) as exc:
        raise InputFileError(f"{path} is not a readable CSV file: {exc}") from None
    unknown = [c for c in header if c not in COLUMNS]
    if unknown:
        raise BatchError(f"{path}: unknown column(s) {', '.join(unknown)} (known: {', '.join(COLUMNS)})")
    if "name" not in header or not ({"text", "audio"} & set(header)):
        raise BatchError(f"{path} needs a 'name' column and a 'text' or 'audio' column")
    rows: list[BatchRow] = []
    seen: set[str] = set()
    base = path.resolve().parent
    for number, record in enumerate(records, 1):
        cells = {str(k).strip(): (v or "").strip() for k, v in record.items() if k is not None}
        where = f"{path} row {number}"
        name = cells.get("name", "")
        if not NAME.match(name) or name in (".", ".."):
            raise BatchError(f"{where}: name {name!r} must be letters, digits, '_', '-' or '.' (a folder name)")
        if name in seen or name == FACES:
            raise BatchError(f"{where}: the name {name!r} is {'reserved' if name == FACES else 'used twice'}")
        seen.add(name)
        text, audio = cells.get("text", ""), cells.get("audio", "")
        if bool(text) == bool(audio):
            raise BatchError(f"{where}: give either text (speak) or audio (sync), not {'both' if text else 'neither'}")
        if text and cells.get("transcript"):
            raise BatchError(f"{where}: a transcript goes with audio (sync); a text row says its text")
        audio_path = str((base / audio).resolve()) if audio else ""
        if language and not cells.get("language"):
            cells["language"] = language
        if cells.get("lexicon"):
            cells["lexicon"] = str((base / cells["lexicon"]).resolve())
        elif lexicon is not None:
            cells["lexicon"] = str(Path(lexicon).resolve())
        if cells.get("lexicon") and not Path(cells["lexicon"]).is_file():
            raise InputFileError(f"{where}: no lexicon file {cells['lexicon']}")
        options = tuple((c, cells[c]) for c in OPTION_COLUMNS if cells.get(c))
        rows.append(
            BatchRow(number, name, "speak" if text else "sync", text, audio_path, cells.get("transcript") or None, options, str(Path(out_dir) / name))
        )
    if not rows:
        raise BatchError(f"{path} has no rows")
    return rows


def is_up_to_date(row: BatchRow) -> bool:
    """Whether the row's shot exists and was made from the row's current inputs."""
    folder = Path(row.out_dir)
    stamp = folder / STAMP
    if not all((folder / f).is_file() for f in ("shot.usda", "track.usda", "anim.usdc")) or not stamp.is_file():
        return False
    try:
        return json.loads(stamp.read_text())["key"] == row.key()
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _boolean(value: str) -> bool:
    lowered = value.lower()
    if lowered in ("1", "true", "yes", "on"):
        return True
    if lowered in ("0", "false", "no", "off"):
        return False
    raise BatchError(f"expressions must be true or false, got {value!r}")


def _shot_options(row: BatchRow, shared_face: str | None):
    from .pipeline import BUILTIN, ShotOptions

    cells = dict(row.options)
    converters: dict[str, Callable[[str], object]] = {"fps": int, "reduction": int, "modifier": float, "seed": int, "expressions": _boolean}
    values: dict[str, object] = {}
    for column in ("face", "fps", "visemes", "reduction", "interp", "modifier", "seed", "expressions", "language", "lexicon"):
        if column in cells:
            try:
                values["interpolation" if column == "interp" else column] = converters.get(column, str)(cells[column])
            except ValueError:
                raise BatchError(f"{column} {cells[column]!r} is not a valid value") from None
    face = str(values.get("face", BUILTIN))
    if shared_face and face == BUILTIN:
        values["face"] = shared_face
    return ShotOptions(**values)  # type: ignore[arg-type]


_warm = False


def warm_worker(shared: bool = False) -> None:
    """Load the acoustic model once per worker process; later rows reuse it.

    A ``shared`` worker, one of several on the same CPUs, scores on one
    thread: the CPUs are already shared out between the workers.
    """
    global _warm
    if not _warm:
        from .speech.acoustic_model import load_model, scoring_threads

        if shared:
            scoring_threads(1)
        load_model()
        _warm = True


def run_row(row: BatchRow, shared_face: str | None = None) -> RowResult:
    """Make one row's shot (in a worker); failures come back as a ``failed`` result."""
    warm_worker()
    from .pipeline import speak, sync

    started = time.perf_counter()
    try:
        options = _shot_options(row, shared_face)
        cells = dict(row.options)
        if row.kind == "speak":
            shot = speak(row.text, row.out_dir, engine=cells.get("engine", "espeak-ng"), voice=cells.get("voice"), options=options)
        else:
            shot = sync(row.audio, row.out_dir, transcript=row.transcript, options=options)
        atomic_write_text(Path(row.out_dir) / STAMP, json.dumps({"key": row.key(), "row": row.index, "kind": row.kind}) + "\n")
        return RowResult(row.index, row.name, row.kind, "done", str(shot), _audio_seconds(row), time.perf_counter() - started)
    except Exception as exc:  # a row's failure is reported; the batch goes on
        message = str(exc) if isinstance(exc, UsdFaceError) else f"{type(exc).__name__}: {exc}"
        return RowResult(row.index, row.name, row.kind, "failed", "", 0.0, time.perf_counter() - started, " ".join(message.split()))


def _shared_builtin_face(out: Path, rows: Sequence[BatchRow]) -> str | None:
    """Put the built-in face (copied from the cache, so it is current) where every row that uses it finds it; its path."""
    from .pipeline import BUILTIN

    if not any(dict(r.options).get("face", BUILTIN) == BUILTIN for r in rows):
        return None
    from .face.builtin_asset import place_builtin_face

    return str(place_builtin_face(0, out / FACES / "builtin.usdc").resolve())


def run_batch(
    manifest: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    workers: int = 1,
    scheduler: str | None = None,
    force: bool = False,
    on_result: Callable[[RowResult], None] | None = None,
    on_start: Callable[[int], None] | None = None,
    language: str | None = None,
    lexicon: str | os.PathLike[str] | None = None,
) -> BatchResult:
    """Make every row's shot under ``out_dir``; rows that are up to date are skipped unless ``force``.

    ``on_start(total)`` is called once with the number of rows, ``on_result``
    once per row as it finishes (skipped rows first). ``language`` is the
    language of the rows whose ``language`` cell is empty (an unknown code
    is an :class:`~usdface.errors.OptionError` before any row runs), and
    ``lexicon`` the pronunciation lexicon file of those without a
    ``lexicon`` cell (a missing one is an :class:`InputFileError` before
    any row runs). A row whose lexicon changed runs again.
    """
    if workers < 1:
        raise BatchError(f"workers must be >= 1, got {workers}")
    if language is not None:
        from .languages import language as resolve

        language = resolve(language).code
    started = time.perf_counter()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} is a file, not a folder for the batch")
    out.mkdir(parents=True, exist_ok=True)
    rows = read_manifest(manifest, out, language, lexicon)
    report = on_result or (lambda result: None)
    if on_start:
        on_start(len(rows))
    results: dict[int, RowResult] = {}
    pending = []
    for row in rows:
        if not force and is_up_to_date(row):
            results[row.index] = RowResult(row.index, row.name, row.kind, "skipped", str(Path(row.out_dir) / "shot.usda"), _audio_seconds(row))
            report(results[row.index])
        else:
            pending.append(row)
    if pending:
        face = _shared_builtin_face(out, pending)
        run = _run_distributed(pending, face, scheduler) if scheduler else _run_local(pending, face, workers)
        for result in run:
            results[result.index] = result
            report(result)
    ordered = tuple(results[row.index] for row in rows)
    summary = _write_summary(out / SUMMARY, ordered)
    counts = {status: sum(r.status == status for r in ordered) for status in ("done", "skipped", "failed")}
    return BatchResult(ordered, summary, time.perf_counter() - started, counts)


def _audio_seconds(row: BatchRow) -> float:
    """The length of the row's dialogue: its recording, or the speech its shot holds (0 when unreadable)."""
    import soundfile

    from .usd.shot import ShotPaths

    try:
        return float(soundfile.info(row.audio or str(ShotPaths(Path(row.out_dir)).dialogue)).duration)
    except (OSError, RuntimeError):  # soundfile's errors are RuntimeErrors
        return 0.0


def _preload() -> None:
    """Import what a row runs and load the acoustic model, so that workers forked from this process start warm.

    Each worker would otherwise import it all for itself, on the CPUs the other workers decode on.
    """
    for module in ROW_MODULES:
        importlib.import_module(module)
    from .speech.acoustic_model import load_model, one_blas_thread

    load_model()
    with one_blas_thread():  # finds the BLAS library (threadpoolctl)
        pass


def _run_local(rows: Sequence[BatchRow], face: str | None, workers: int) -> Iterator[RowResult]:
    if workers == 1:
        for row in rows:
            yield run_row(row, face)
        return
    _preload()
    with ProcessPoolExecutor(workers, initializer=warm_worker, initargs=(True,)) as pool:
        futures = [pool.submit(run_row, row, face) for row in rows]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            for future in futures:
                future.cancel()


def _run_distributed(rows: Sequence[BatchRow], face: str | None, scheduler: str) -> Iterator[RowResult]:
    client = dask_client(scheduler)
    from distributed import as_completed as completed

    token = uuid.uuid4().hex[:8]
    try:
        futures = [client.submit(run_row, row, face, key=f"usdface-batch-{row.name}-{token}", pure=False) for row in rows]
        for future in completed(futures, loop=client.loop):
            yield future.result()
    finally:
        client.close()


def _write_summary(path: Path, results: Sequence[RowResult]) -> Path:
    with atomic_open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
        writer.writeheader()
        for result in results:
            record = asdict(result)
            record["row"] = record.pop("index")
            record["audio_seconds"] = f"{result.audio_seconds:.3f}"
            record["wall_seconds"] = f"{result.wall_seconds:.3f}"
            writer.writerow({k: record[k] for k in SUMMARY_COLUMNS})
    return path


