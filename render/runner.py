"""Running frames: local worker threads or a Dask ``distributed`` cluster, with retries and progress.

Mitsuba already spreads one frame over every core, so local parallelism is
by threads (``workers``), each with its own scene; a Dask scheduler address
sends frames to a cluster, where each worker process builds the scene once
per job and keeps it for the frames it gets. A frame that fails is retried
(``retries`` times) and reported; the other frames go on.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass

from usdface.cluster import dask_client
from usdface.errors import RenderSettingsError, UsdFaceError

from .pipeline import FrameRenderer, RenderJob

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FrameResult:
    """How one frame went: its EXR path, or the error of its last attempt."""

    frame: int
    path: str | None
    attempts: int
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def run_frames(
    job: RenderJob,
    frames: Sequence[int],
    workers: int = 1,
    scheduler: str | None = None,
    retries: int = 1,
    progress: bool = False,
) -> list[FrameResult]:
    """Render ``frames`` of ``job`` locally (``workers`` threads) or on the Dask ``scheduler``; results in frame order."""
    if workers < 1:
        raise RenderSettingsError(f"workers must be >= 1, got {workers}")
    if retries < 0:
        raise RenderSettingsError(f"retries must be >= 0, got {retries}")
    if not frames:
        return []
    with _progress_bar(len(frames), job.name, progress) as advance:
        if scheduler:
            results = _run_distributed(job, frames, scheduler, retries, advance)
        else:
            results = _run_local(job, frames, workers, retries, advance)
    for result in results:
        if not result.ok:
            log.error("frame %d failed after %d attempt(s): %s", result.frame, result.attempts, result.error)
    return sorted(results, key=lambda r: r.frame)


def _run_local(
    job: RenderJob, frames: Sequence[int], workers: int, retries: int, advance: Callable[[FrameResult], None]
) -> list[FrameResult]:
    # Building a Mitsuba scene while another thread renders can crash, so every
    # worker's renderer is built here, one after the other, before any frame starts.
    count = min(workers, len(frames))
    idle: queue.Queue[FrameRenderer] = queue.Queue()
    renderers = []
    try:
        for _ in range(count):
            renderers.append(FrameRenderer(job))
            idle.put(renderers[-1])
    except BaseException:
        for built in renderers:
            built.close()
        raise

    def attempt(pool: ThreadPoolExecutor, frame: int) -> Future:
        """A future that resolves once ``frame`` is rendered and its EXR written."""
        done: Future = Future()

        def task() -> None:
            renderer = idle.get()
            try:
                written = renderer.render(frame)
            except BaseException as exc:
                done.set_exception(exc)
                return
            finally:
                idle.put(renderer)
            written.add_done_callback(
                lambda w: done.set_exception(w.exception()) if w.exception() else done.set_result(str(w.result()))
            )

        pool.submit(task)
        return done

    results: list[FrameResult] = []
    pool = ThreadPoolExecutor(max_workers=count, thread_name_prefix="usdface-render")
    try:
        pending = {attempt(pool, frame): (frame, 1) for frame in frames}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                frame, attempts = pending.pop(future)
                error = future.exception()
                if error is None:
                    result = FrameResult(frame, future.result(), attempts)
                elif attempts <= retries:
                    log.warning("frame %d failed (%s); retrying", frame, error)
                    pending[attempt(pool, frame)] = (frame, attempts + 1)
                    continue
                else:
                    result = FrameResult(frame, None, attempts, _describe(error))
                results.append(result)
                advance(result)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        for renderer in renderers:
            renderer.close()
    return results


def _describe(error: BaseException) -> str:
    return str(error) if isinstance(error, UsdFaceError) else f"{type(error).__name__}: {error}"


_worker_renderers: dict[RenderJob, FrameRenderer] = {}
_worker_lock = threading.Lock()


def render_frame_task(job: RenderJob, frame: int) -> str:
    """Render one frame on a cluster worker, which keeps its renderer for the job's next frames.

    A worker process renders one frame at a time (Mitsuba already uses every
    core for it, and building a scene while another thread renders is not
    safe), so extra worker threads only queue.
    """
    with _worker_lock:
        if job not in _worker_renderers:
            for previous in _worker_renderers.values():
                previous.close()
            _worker_renderers.clear()  # one shot at a time per worker keeps memory bounded
            _worker_renderers[job] = FrameRenderer(job)
        return str(_worker_renderers[job].render(frame).result())


def _run_distributed(
    job: RenderJob, frames: Sequence[int], scheduler: str, retries: int, advance: Callable[[FrameResult], None]
) -> list[FrameResult]:
    client = dask_client(scheduler)
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    results: list[FrameResult] = []
    try:
        futures = {
            client.submit(render_frame_task, job, frame, key=f"usdface-render-{job.name}-{frame}-{token}", pure=False, retries=retries): frame
            for frame in frames
        }
        for future in as_completed(futures, loop=client.loop):
            frame = futures[future]
            try:
                result = FrameResult(frame, future.result(), 1)
            except Exception as exc:  # the worker's exception, re-raised here
                result = FrameResult(frame, None, retries + 1, _describe(exc))
            results.append(result)
            advance(result)
    finally:
        client.close()
    return results


@contextlib.contextmanager
def _progress_bar(total: int, name: str, enabled: bool) -> Iterator[Callable[[FrameResult], None]]:
    """A rich progress bar with ETA on stderr (or nothing when disabled)."""
    if not enabled:
        yield lambda result: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    failed = 0
    started = time.perf_counter()
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[failed]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    ) as bar:
        task = bar.add_task(f"render {name}", total=total, failed="")

        def advance(result: FrameResult) -> None:
            nonlocal failed
            failed += 0 if result.ok else 1
            bar.update(task, advance=1, failed=f"{failed} failed" if failed else "")

        yield advance
    log.info("rendered %d frame(s) in %.1f s", total, time.perf_counter() - started)
