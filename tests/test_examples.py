"""The example scripts run as documented."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import REPO


def test_speak_and_edit_example(tmp_path):
    result = subprocess.run(
        [sys.executable, str(REPO / "examples" / "speak_and_edit.py"), str(tmp_path / "shot")],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    edited = [line for line in result.stdout.splitlines() if line.endswith("(edited)")]
    assert len(edited) == 2 and " MBP " in edited[0], result.stdout  # the closure and its trimmed neighbour
