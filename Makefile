# The front door. `make demo` and `make test` set up everything they need on a fresh
# Debian/Ubuntu machine with Python 3.11: the Debian package open3d needs, a virtual
# environment (torch first, then the pinned package), and the anny body-model cache.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
BIN := $(VENV)/bin
export ICON_CACHE_DIR ?= $(CURDIR)/.cache
export WARP_CACHE_PATH ?= $(ICON_CACHE_DIR)/warp
CORES ?= 2
DEMO_INPUT := resources/demo/input/demo.mp4
STAMP_SYS := $(VENV)/.sysdeps
STAMP_PY := $(VENV)/.installed
STAMP_CACHE := $(ICON_CACHE_DIR)/anny/.ready
# the Khronos glTF-Validator (npm), pinned: the tests check every GLB kind with it
GLTF_VALIDATOR_VERSION := 2.0.0-dev.3.10
STAMP_GLTF := $(ICON_CACHE_DIR)/node/.gltf-validator-$(GLTF_VALIDATOR_VERSION)

.PHONY: setup demo report test lint bench clean-results help

help:
	@echo "make demo   set up, then run the workflow on the generated demo video (results/demo/)"
	@echo "make report one HTML page of the demo's pictures, with captions (results/report.html)"
	@echo "make test   set up, then run the test suite"
	@echo "make lint   ruff + snakemake --lint"
	@echo "make bench  renderer benchmark (JSON on the last line)"

setup: $(STAMP_CACHE) $(STAMP_GLTF)

# open3d needs libusb-1.0 (a Debian package); installed when missing and we are root.
$(STAMP_SYS):
	@mkdir -p $(VENV)
	@if ! ldconfig -p | grep -q 'libusb-1.0.so.0'; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0; \
	  else \
	    echo "open3d needs libusb-1.0: run 'sudo apt-get install libusb-1.0-0'" >&2; exit 1; \
	  fi; \
	fi
	@touch $@

# torch FIRST (a CPU build from local disk); any other torch request pulls a CUDA build.
$(STAMP_PY): pyproject.toml $(STAMP_SYS)
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e ".[dev]"
	@touch $@

# Built once here, never by parallel jobs (the library also takes a file lock).
$(STAMP_CACHE): $(STAMP_PY)
	$(BIN)/icon setup-cache
	@touch $@

# Optional: without npm (or the network) the GLB validator tests skip, saying so; the
# set-up never fails here and tries again next time (the stamp is left out).
$(STAMP_GLTF):
	@if ! command -v npm >/dev/null 2>&1; then \
	  echo "npm not found: skipping gltf-validator (the GLB validator tests will skip)"; \
	elif npm install --prefix $(ICON_CACHE_DIR)/node --no-audit --no-fund --save-exact \
	    gltf-validator@$(GLTF_VALIDATOR_VERSION); then \
	  touch $@; \
	else \
	  echo "npm install gltf-validator failed: the GLB validator tests will skip" >&2; \
	fi

$(DEMO_INPUT): icon/stages/demo.py icon/synth/garments.py | $(STAMP_CACHE)
	$(BIN)/icon demo-input $(dir $(DEMO_INPUT))

demo: $(STAMP_CACHE) $(DEMO_INPUT)
	$(BIN)/snakemake --cores $(CORES)
	@echo "demo done: see results/demo/ (mesh_sheet.png, coloured/ with the clothed meshes, avatar/ with avatar.glb and motion.gif)"

# Snakemake's report of what the last run made (run `make demo` first): contact sheets,
# overlays, turntables, normal maps, loss curves, the avatar's motion, captions.
report: $(STAMP_CACHE)
	$(BIN)/snakemake --cores $(CORES) --report results/report.html
	@echo "report: results/report.html"

test: $(STAMP_CACHE) $(STAMP_GLTF)
	$(BIN)/python -m pytest -q

lint: $(STAMP_PY)
	$(BIN)/ruff check .
	$(BIN)/snakemake --lint

bench: $(STAMP_CACHE)
	$(BIN)/python -m icon.bench render

clean-results:
	rm -rf results logs benchmarks .snakemake
