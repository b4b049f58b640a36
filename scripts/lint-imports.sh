#!/usr/bin/env bash
# Check the import contracts in pyproject.toml ([tool.importlinter]) with
# import-linter. It reads a package from one folder, and render/ is installed as
# usdface.render, so it reads a copy of the package laid out as installed.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
tar -C "$repo" --exclude=__pycache__ --exclude='*.so' -cf - usdface | tar -C "$stage" -xf -
tar -C "$repo" --exclude=__pycache__ -cf - render | tar -C "$stage/usdface" -xf -
cd "$stage"
PYTHONPATH="$stage" "$repo/.venv/bin/lint-imports" "$repo/pyproject.toml" --no-cache "$@"
