"""The benchmark harness: timing helpers, result rows, the results file and table.

A benchmark is a module ``benchmarks/bench_<name>.py`` with a docstring and a
function ``run(quick: bool) -> list[Row]``. Each row measures one case and
carries the ratios that matter, computed from numbers taken in the same run,
so comparisons are side by side on the same machine and load.
"""

from __future__ import annotations

import compileall
import functools
import gc
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS_FILE = HERE / "results.json"
README_FILE = HERE / "README.md"
TABLE_BEGIN = "<!-- results:begin -->"
TABLE_END = "<!-- results:end -->"


@dataclass
class Row:
    """One measured case of a benchmark."""

    benchmark: str
    case: str
    metrics: dict[str, float] = field(default_factory=dict)
    ratios: dict[str, float] = field(default_factory=dict)
    note: str = ""


def best_time(function: Callable[[], object], repeat: int = 3, warmup: int = 0) -> float:
    """Best wall time in seconds of ``repeat`` calls (after ``warmup`` untimed calls)."""
    for _ in range(warmup):
        function()
    times = []
    for _ in range(repeat):
        gc.collect()
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def median_time(function: Callable[[], object], repeat: int = 5) -> float:
    """Median wall time in seconds of ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far, in MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def machine() -> dict[str, str]:
    """A short description of where the numbers were taken."""
    return {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "python": platform.python_version(),
        "platform": platform.platform(terse=True),
        "cpus": str(os.cpu_count()),
        "processor": _cpu_model(),
    }


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _format(value: float) -> str:
    if value == 0:
        return "0"
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    if abs(value) >= 10:
        return f"{value:.1f}"
    if abs(value) >= 0.01:
        return f"{value:.3f}"
    return f"{value:.2e}"


def markdown_table(rows: list[Row]) -> str:
    """The rows as a Markdown table (metrics and ratios as ``name=value`` lists)."""
    lines = ["| benchmark | case | measured | ratios | note |", "|---|---|---|---|---|"]
    for row in rows:
        metrics = ", ".join(f"{k}={_format(v)}" for k, v in row.metrics.items())
        ratios = ", ".join(f"{k}={_format(v)}" for k, v in row.ratios.items())
        lines.append(f"| {row.benchmark} | {row.case} | {metrics} | {ratios} | {row.note} |")
    return "\n".join(lines)


def merge_results(rows: list[Row], ran: list[str], path: Path = RESULTS_FILE) -> dict:
    """Replace the rows of the benchmarks that ran in ``path``; keep the others."""
    previous = json.loads(path.read_text()) if path.is_file() else {"rows": []}
    kept = [r for r in previous.get("rows", []) if r["benchmark"] not in ran]
    # Where and when each benchmark's rows were measured (a run of some benchmarks keeps the others' machine).
    earlier = previous.get("machines") or {r["benchmark"]: previous["machine"] for r in kept if "machine" in previous}
    here = machine()
    machines = {name: info for name, info in earlier.items() if name not in ran and any(r["benchmark"] == name for r in kept)}
    machines.update({name: here for name in ran})
    return {"machine": here, "machines": machines, "rows": kept + [asdict(r) for r in rows]}


def write_outputs(document: dict) -> None:
    """Write results.json and refresh the table in benchmarks/README.md."""
    from usdface.fileio import atomic_write_text

    atomic_write_text(RESULTS_FILE, json.dumps(document, indent=2) + "\n")
    rows = [Row(**r) for r in document["rows"]]
    machines = document.get("machines") or {row.benchmark: document["machine"] for row in rows}
    runs: dict[tuple[str, ...], list[str]] = {}
    for name, info in machines.items():
        runs.setdefault((info["date"], info["processor"], info["cpus"], info["python"], info["platform"]), []).append(name)
    lines = [
        f"Measured {date} on {processor} ({cpus} CPUs), Python {python}, {system}: {', '.join(names)}."
        for (date, processor, cpus, python, system), names in sorted(runs.items())
    ]
    table = "\n".join(lines) + f"\n\n{markdown_table(rows)}"
    text = README_FILE.read_text()
    if TABLE_BEGIN in text and TABLE_END in text:
        head, rest = text.split(TABLE_BEGIN, 1)
        _, tail = rest.split(TABLE_END, 1)
        atomic_write_text(README_FILE, f"{head}{TABLE_BEGIN}\n{table}\n{TABLE_END}{tail}")


@dataclass(frozen=True)
class ChildRun:
    """One timed child process: wall and CPU seconds, peak resident MiB and its stdout."""

    wall_s: float
    cpu_s: float
    peak_mib: float
    stdout: str


def run_child(command: list[str]) -> ChildRun:
    """Run ``command`` to completion; its wall and CPU time and its own peak memory."""
    with tempfile.TemporaryFile("w+") as stdout, tempfile.TemporaryFile("w+") as stderr:
        start = time.perf_counter()
        process = subprocess.Popen(command, stdout=stdout, stderr=stderr, stdin=subprocess.DEVNULL)
        try:
            _, status, usage = os.wait4(process.pid, 0)
        except BaseException:
            process.kill()
            process.wait()
            raise
        wall = time.perf_counter() - start
        process.returncode = os.waitstatus_to_exitcode(status)
        stdout.seek(0)
        stderr.seek(0)
        if process.returncode != 0:
            raise RuntimeError(f"{Path(command[0]).name} exited with {process.returncode}: {stderr.read()[-2000:]}")
        return ChildRun(wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, stdout.read())


def median_run(runs: list[ChildRun]) -> ChildRun:
    """The run with the median wall time (the lower middle one for an even count)."""
    return sorted(runs, key=lambda run: run.wall_s)[(len(runs) - 1) // 2]


def usdface_command() -> Path:
    """The ``usdface`` console script of this interpreter's environment, else of the project's ``.venv``.

    The package is byte-compiled first, as ``make setup`` and a regular install
    leave it, so timed processes do not compile it from source.
    """
    _byte_compile_package()
    beside = Path(sys.executable).with_name("usdface")
    return beside if beside.is_file() else HERE.parent / ".venv" / "bin" / "usdface"


@functools.cache
def _byte_compile_package() -> None:
    """Write the package's ``__pycache__`` (once per benchmark run; up-to-date files are skipped).

    ``render/`` is the package's ``usdface.render``.
    """
    for folder in ("usdface", "render"):
        if not compileall.compile_dir(str(HERE.parent / folder), quiet=1):
            raise RuntimeError(f"{folder}/ did not byte-compile")
