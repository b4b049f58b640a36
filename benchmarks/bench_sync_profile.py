"""Where a `usdface sync` process spends its time: imports, features, acoustic scores, the searches, adaptation, the transcript check, USD writing and the bake.

On the sync benchmark's 5 s and 60 s clips (``bench_sync.make_clip``), two
fresh processes per clip run the ``usdface`` command line's entry point:

- one under ``python -X importtime``: ``imports_s`` is the sum of the
  top-level import times it reports (every module the run imports, lazy
  imports included);
- one under :mod:`cProfile`: each stage is the cumulative time of the
  function that does it (acoustic scoring's threads are waited for inside
  ``senone_scores``). Acoustic scores and searches happen inside the
  alignment passes and the transcript check and are counted in those too.
  The profiler slows Python code more than numpy's, so the shares are
  indicative; ``profiled_s`` is that run's wall.

``wall_s`` is the whole ``usdface sync`` process without a profiler (the
median of 3, all cores). The start-up floor row times processes that only
start the interpreter and import numpy, USD and pocketsphinx, which any
``usdface sync`` must.
"""

from __future__ import annotations

import pstats
import subprocess
import sys
import tempfile
from pathlib import Path

from .bench_sync import make_clip
from .harness import Row, median_run, run_child, usdface_command

# stage -> the (file name, function name) whose cumulative time it is
STAGES = {
    "audio_load_s": ("audio.py", "load_audio"),
    "model_load_s": ("acoustic_model.py", "load_model"),
    "features_s": ("features.py", "cepstra"),
    "alignment_passes_s": ("align.py", "_align_piece"),
    "acoustic_scores_s": ("acoustic_model.py", "senone_scores"),
    "searches_s": ("viterbi.py", "search"),
    "adaptation_s": ("adaptation.py", "adapt"),
    "transcript_check_s": ("align.py", "_recognise"),
    "stress_lookup_s": ("align.py", "_stresses"),
    "refinement_s": ("refine.py", "refine_segments"),
    "face_asset_s": ("pipeline.py", "face_asset"),
    "track_layer_s": ("track_prims.py", "write_track_layer"),
    "shot_layers_s": ("shot.py", "write_shot_layers"),
    "bake_s": ("bake.py", "bake"),
}

# argv: the profile to write, then the usdface arguments
_PROFILED = """\
import cProfile, sys
from usdface.cli import run
profiler = cProfile.Profile()
status = profiler.runcall(run, sys.argv[2:])
profiler.dump_stats(sys.argv[1])
sys.exit(status)
"""


# Processes that only start the interpreter and import what any `usdface sync` must: the floor under its wall time.
FLOORS = {
    "python_s": "pass",
    "numpy_s": "import numpy",
    "numpy_usd_s": "import numpy, pxr.Usd",
    "numpy_usd_pocketsphinx_s": "import numpy, pxr.Usd, pocketsphinx",
}
FLOOR_RUNS = 7


def floor_row() -> Row:
    """Median wall seconds of each FLOORS process, taking turns, and the most x real time it leaves a 5 s clip."""
    runs: dict[str, list] = {name: [] for name in FLOORS}
    for _ in range(FLOOR_RUNS):
        for name, code in FLOORS.items():
            runs[name].append(run_child([sys.executable, "-c", code]))
    metrics = {name: median_run(done).wall_s for name, done in runs.items()}
    return Row("sync_profile", f"start-up floor: interpreter and imports only, median of {FLOOR_RUNS}", metrics,
               {"5 s / numpy_usd_s": 5.0 / metrics["numpy_usd_s"]},
               "the most x real time a process that imports numpy and USD can reach on a 5 s clip; goal 25x")


def run(quick: bool) -> list[Row]:
    rows = [floor_row()]
    for name, seconds in (("5 s", 5.0),) if quick else (("5 s", 5.0), ("60 s", 60.0)):
        clip = make_clip(seconds)
        with tempfile.TemporaryDirectory() as tmp:
            args = ["sync", str(clip.wav), "--transcript", str(clip.transcript), "--out"]
            wall = median_run([run_child([str(usdface_command()), *args, f"{tmp}/plain{k}"]) for k in range(3)])
            metrics = {"audio_s": seconds, "wall_s": wall.wall_s, "cpu_s": wall.cpu_s,
                       "imports_s": _import_seconds([*args, f"{tmp}/imports"])}
            metrics |= _profiled_stages([*args, f"{tmp}/profiled"], Path(tmp) / "sync.prof")
        rows.append(Row("sync_profile", f"usdface sync, {name} clip (espeak-ng speech, with transcript)", metrics, {},
                        "imports from -X importtime; stages are cumulative times under cProfile (scoring threads waited for inside acoustic_scores)"))
    return rows


# -X importtime times only the import statement's path: a module loaded by importlib.import_module (the command
# line's commands, the lazy names of usdface.speech and usdface.face) would be missing. The child loads those
# through __import__ instead, which it times.
_TIMED_IMPORTS = """\
import importlib, importlib.util, sys
def import_module(name, package=None):
    full = importlib.util.resolve_name(name, package)
    __import__(full)
    return sys.modules[full]
importlib.import_module = import_module
from usdface.cli import run
sys.exit(run(sys.argv[1:]))
"""


def _import_seconds(args: list[str]) -> float:
    """Sum of the top-level import times ``-X importtime`` reports for ``usdface ARGS`` (lazy imports included)."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", _TIMED_IMPORTS, *args], capture_output=True, text=True, check=True)
    total_us = 0
    for line in done.stderr.splitlines():
        fields = line.split("|")
        # "import time: self | cumulative | name", the name indented one space more per level of nesting
        if line.startswith("import time:") and len(fields) == 3 and fields[1].strip().isdigit() and not fields[2].startswith("  "):
            total_us += int(fields[1])
    return total_us / 1e6


def _profiled_stages(args: list[str], out: Path) -> dict[str, float]:
    """The profiled run's wall time and each stage's cumulative seconds."""
    child = run_child([sys.executable, "-c", _PROFILED, str(out), *args])
    stats = pstats.Stats(str(out)).stats  # type: ignore[attr-defined]
    stages = {"profiled_s": child.wall_s}
    for stage, (file_name, function) in STAGES.items():
        stages[stage] = sum(entry[3] for (path, _, name), entry in stats.items() if name == function and Path(path).name == file_name)
    return stages
