"""Shared fixtures: where the reference assets are, and how to run the CLI."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

import usdface  # noqa: F401  (registers the schema before any test touches USD)

# In CI (the CI environment variable set, as .ci/run does) hypothesis draws the
# same examples on every run and keeps no example database, so a run there
# passes or fails the same way every time; local runs keep exploring new
# examples. Every failure found either way becomes an @example. Nothing in CI
# depends on timing (no deadline, no too-slow health check). Both profiles
# derive from hypothesis's own defaults, whatever hypothesis guessed of CI.
_DEFAULTS = settings.get_profile("default")
settings.register_profile(
    "ci", _DEFAULTS, derandomize=True, database=None, deadline=None,
    suppress_health_check=[HealthCheck.too_slow], print_blob=True,
)
settings.register_profile("explore", _DEFAULTS, print_blob=True)
settings.load_profile("ci" if os.environ.get("CI", "").lower() not in ("", "0", "false") else "explore")

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"
ICT_FACEXMODEL = SHARED / "assets" / "ict-facekit" / "FaceXModel"


@pytest.fixture(scope="module")
def user_cache(tmp_path_factory):
    """A fresh usdface user cache folder (``USDFACE_CACHE_DIR``) for the tests of one module."""
    folder = tmp_path_factory.mktemp("usdface-cache")
    previous = os.environ.get("USDFACE_CACHE_DIR")
    os.environ["USDFACE_CACHE_DIR"] = str(folder)
    yield folder
    if previous is None:
        del os.environ["USDFACE_CACHE_DIR"]
    else:
        os.environ["USDFACE_CACHE_DIR"] = previous


@pytest.fixture(scope="session")
def ict_dir() -> Path:
    """The ICT-FaceKit FaceXModel folder from ../shared; skips when it is absent."""
    if not (ICT_FACEXMODEL / "generic_neutral_mesh.obj").is_file():
        pytest.skip(f"ICT-FaceKit reference asset not present at {ICT_FACEXMODEL}")
    return ICT_FACEXMODEL


def usdface_command() -> list[str]:
    """The installed console script, or the module entry point beside this Python."""
    script = Path(sys.executable).parent / "usdface"
    return [str(script)] if script.is_file() else [sys.executable, "-m", "usdface"]


@pytest.fixture
def run_cli():
    """Run the ``usdface`` command line; returns the CompletedProcess."""

    def run(*args: str, check: bool = True, env: dict[str, str] | None = None, cwd: Path | None = None):
        result = subprocess.run(
            [*usdface_command(), *args],
            capture_output=True,
            text=True,
            env=env if env is not None else dict(os.environ),
            cwd=cwd,
            timeout=600,
        )
        if check and result.returncode != 0:
            raise AssertionError(f"usdface {' '.join(args)} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}")
        return result

    return run


def studio_url(process: subprocess.Popen, timeout: float = 60.0) -> str:
    """The URL a ``usdface studio`` process printed, once its server answers."""
    import httpx

    line = process.stdout.readline()
    assert line.startswith("usdface studio: http://localhost:"), line
    url = line.split(": ", 1)[1].strip()
    deadline = time.monotonic() + timeout
    while True:
        try:
            assert httpx.get(f"{url}api/state", timeout=30).status_code == 200
            return url
        except httpx.ConnectError:
            assert time.monotonic() < deadline, "the studio did not answer"
            time.sleep(0.05)
