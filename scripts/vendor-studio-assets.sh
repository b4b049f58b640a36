#!/usr/bin/env bash
# Rebuild the studio's vendored browser modules (usdface/studio/static/vendor/)
# from the npm registry: three.js with OrbitControls and GLTFLoader, bundled
# into one minified ES module with esbuild, and three.js's licence beside it.
# Run by `make studio-assets`; needs node and npm. The studio itself loads
# nothing from the network.
set -euo pipefail

THREE_VERSION="${THREE_VERSION:-0.187.0}"
ESBUILD_VERSION="${ESBUILD_VERSION:-0.28.2}"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENDOR="$HERE/usdface/studio/static/vendor"

command -v npm >/dev/null || { echo "vendor-studio-assets: npm is needed (apt-get install npm)" >&2; exit 1; }
SCRATCH="$(mktemp -d)"
trap 'rm -rf "$SCRATCH"' EXIT

cd "$SCRATCH"
npm init --yes >/dev/null
npm install --no-save --no-audit --no-fund --silent "three@$THREE_VERSION" "esbuild@$ESBUILD_VERSION"
cat > entry.js <<'JS'
export * from "three";
export { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
export { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
JS
node_modules/.bin/esbuild entry.js --bundle --format=esm --minify --legal-comments=none \
  --outfile=three-bundle.min.js --log-level=warning

mkdir -p "$VENDOR"
{
  echo "/* three.js r${THREE_VERSION#0.} with OrbitControls and GLTFLoader (three.js examples), MIT licence: see LICENSE-three.txt */"
  cat three-bundle.min.js
} > "$VENDOR/three-bundle.min.js"
cp node_modules/three/LICENSE "$VENDOR/LICENSE-three.txt"
echo "three@$THREE_VERSION bundled by esbuild@$ESBUILD_VERSION" > "$VENDOR/VERSIONS.txt"
ls -l "$VENDOR"
