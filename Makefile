# usdface: two commands set everything up from nothing.
#   make demo   - install, then run the main job on the built-in face
#   make test   - install, then check the import layers, ruff and mypy, and run the whole test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
DEMO_DIR ?= demo

.PHONY: setup system venv bytecode node-tools demo test check lint bench clean

setup: system venv bytecode node-tools

system:
	bash scripts/install-system-deps.sh

venv: $(STAMP)

$(STAMP): pyproject.toml usdface/speech/_viterbi.c usdface/speech/_scoring.c
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# Byte-compile the package (render/ is its usdface.render) as a regular install
# does (an editable install does not), so no process pays for compiling it,
# even with PYTHONDONTWRITEBYTECODE.
bytecode: venv
	$(BIN)/python -m compileall -q usdface render

# The npm glTF tools (gltfpack, glTF Transform) the face-import tests compress heads with.
NODE_TOOLS := tests/node/node_modules/.installed-stamp

node-tools: $(NODE_TOOLS)

$(NODE_TOOLS): tests/node/package.json tests/node/package-lock.json
	cd tests/node && npm ci --no-audit --no-fund --loglevel=error
	touch $(NODE_TOOLS)

demo: setup
	$(BIN)/usdface env --check
	$(BIN)/usdface speak "Hello, world. This is usdface, speaking on its built-in face." -o $(DEMO_DIR)/shot
	$(BIN)/usdface track $(DEMO_DIR)/shot/shot.usda --format tsv
	$(BIN)/usdface render $(DEMO_DIR)/shot/shot.usda -o $(DEMO_DIR)/render --res 480x360 --spp 16 --contact-sheet --movie
	@echo "demo: shot in $(DEMO_DIR)/shot, frames, contact sheet and movie in $(DEMO_DIR)/render"

test: setup lint
	$(BIN)/python -m pytest

# The edit loop's fast lane: the suite less its slow, browser and network tests (pyproject's markers),
# spread over the machine's cores (pytest-xdist).
check: setup
	$(BIN)/python -m pytest -n auto -m "not slow and not browser and not network"

# The import layers (pyproject's [tool.importlinter]), ruff and mypy.
lint: venv
	bash scripts/lint-imports.sh
	$(BIN)/ruff check usdface render tests benchmarks examples
	$(BIN)/mypy

bench: setup
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache $(DEMO_DIR) tests/node/node_modules

# Rebuild the studio's vendored three.js bundle (usdface/studio/static/vendor/) from npm.
.PHONY: studio-assets
studio-assets:
	bash scripts/vendor-studio-assets.sh
