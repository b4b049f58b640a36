"""Progress of long work, shown by whoever runs it.

Library code says what it is doing with :func:`stage` (a step, with a total
count when it has one) and :func:`advance` (how much of it is done); nothing
is shown unless a reporter is installed with :func:`reporting`. The command
line installs one that draws a progress line on a terminal, so an hour of
audio or a long text shows where it is and can be stopped with Ctrl-C.

>>> seen = []
>>> class Recorder:
...     def begin(self, description, total): seen.append((description, total))
...     def advance(self, done): seen.append(done)
...     def end(self): seen.append("end")
>>> with reporting(Recorder()):
...     with stage("aligning", total=2):
...         advance(1); advance(2)
>>> seen
[('aligning', 2), 1, 2, 'end']
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar
from typing import Protocol


class Reporter(Protocol):
    """What shows progress: a step begins, advances, ends."""

    def begin(self, description: str, total: int | None) -> None: ...

    def advance(self, done: int) -> None: ...

    def end(self) -> None: ...


_reporter: ContextVar[Reporter | None] = ContextVar("usdface_progress", default=None)


@contextlib.contextmanager
def reporting(reporter: Reporter) -> Iterator[None]:
    """Show the progress of the work done inside the block with ``reporter``."""
    token = _reporter.set(reporter)
    try:
        yield
    finally:
        _reporter.reset(token)


@contextlib.contextmanager
def stage(description: str, total: int | None = None) -> Iterator[None]:
    """One step of long work (``total`` parts, when it is counted)."""
    reporter = _reporter.get()
    if reporter is None:
        yield
        return
    reporter.begin(description, total)
    try:
        yield
    finally:
        reporter.end()


def advance(done: int) -> None:
    """``done`` parts of the current step are finished."""
    reporter = _reporter.get()
    if reporter is not None:
        reporter.advance(done)
