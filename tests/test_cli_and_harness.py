"""The console script and the benchmark harness run as a user would run them."""

from __future__ import annotations

import json
import subprocess
import sys

import usdface
from benchmarks.harness import Row, markdown_table, merge_results
from tests.conftest import REPO


def test_version_and_help(run_cli):
    assert run_cli("--version").stdout.strip() == f"usdface {usdface.__version__}"
    assert "env" in run_cli("--help").stdout
    assert "PXR_PLUGINPATH_NAME" in run_cli("env", "--help").stdout


def test_unknown_command_fails(run_cli):
    assert run_cli("no-such-command", check=False).returncode != 0


def test_benchmark_runner_smoke(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--quick", "timesamples"], capture_output=True, text=True, cwd=REPO, timeout=300
    )
    assert result.returncode == 0, result.stderr
    assert "ours/floor=" in result.stdout


def test_results_merge_keeps_benchmarks_that_did_not_run(tmp_path):
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"rows": [{"benchmark": "old", "case": "c", "metrics": {}, "ratios": {}, "note": ""}]}))
    document = merge_results([Row("new", "c", {"t_s": 1.5}, {"a/b": 2.0})], ["new"], path)
    assert [r["benchmark"] for r in document["rows"]] == ["old", "new"]
    assert "t_s=1.500" in markdown_table([Row(**document["rows"][1])])
