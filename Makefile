# The commands everyone uses (developers, hooks and CI alike). `make help` lists them.
SHELL := /bin/bash
.DEFAULT_GOAL := help
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
# The test volumes: small copies kept in the repo (tests/data, each with its README).
DATA ?= $(abspath tests/data)
export VOXRAY_DATA := $(DATA)
# One build runs everywhere: the ray caster picks its AVX2 kernels at run time where the CPU has
# them (x86-64-v3) and its portable loops elsewhere, with the same image either way
# (crates/voxray-core/src/simd.rs detects them; the kernels sit in sample/, transfer/ and skip/avx2.rs). No target-cpu flag is needed for speed.

.PHONY: help install system-deps frontend demo wheel test test-rust test-python bench lint docs fmt clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*## "}; {printf "  make %-12s %s\n", $$1, $$2}'

system-deps: ## system packages (EGL/Mesa for the VTK reference renders, Mesa Vulkan)
	bash scripts/system-deps.sh

$(VENV)/.deps: pyproject.toml
	python3 -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet "maturin>=1.5,<2" numpy SimpleITK matplotlib pillow typer pytest "vtk>=9.3" scikit-image pyvista nibabel xarray trimesh fast-simplification plyfile laspy imageio imageio-ffmpeg anywidget playwright hypothesis atheris ruff mypy "zarr>=3,<4" "ome-zarr>=0.18" fsspec aiohttp "dask[array]" distributed
	# The napari plugin's tests (napari with PyQt5; pytest-qt for make_napari_viewer), NIfTI, the API reference.
	$(PIP) install --quiet "napari[pyqt5]>=0.5" "npe2>=0.7" "pytest-qt>=4.4" "nibabel>=5" "mkdocs>=1.6" "mkdocstrings[python]>=0.26"
	touch $@

# The viewer's front end (TypeScript, frontend/) is built into python/voxray/viewer/static/, which is
# committed and ships in the wheel: without Node.js the committed build is used (docs/viewer.md).
VIEWER_BUILD := python/voxray/viewer/static/build-info.json
FRONTEND_SRC := $(wildcard frontend/src/*) frontend/package.json frontend/package-lock.json frontend/tsconfig.json frontend/build.mjs

frontend/node_modules/.installed: frontend/package.json frontend/package-lock.json
	@if command -v npm >/dev/null 2>&1; then cd frontend && npm ci --no-audit --no-fund --silent && touch node_modules/.installed; fi

$(VIEWER_BUILD): $(FRONTEND_SRC) frontend/node_modules/.installed
	@if command -v npm >/dev/null 2>&1; then cd frontend && npm run --silent build; \
	else echo "frontend: Node.js/npm not found; using the committed viewer build in python/voxray/viewer/static"; fi

frontend: $(VIEWER_BUILD) ## build the viewer's TypeScript (npm ci + esbuild) into python/voxray/viewer/static

install: system-deps $(VENV)/.deps frontend ## build the Rust extension (release) into the venv
	$(VENV)/bin/maturin develop --release --quiet --manifest-path crates/voxray-py/Cargo.toml

demo: install ## install, then render the bundled examples to PNGs under examples/out/
	$(PY) examples/frog_labels.py
	$(PY) examples/ct_head.py
	$(PY) examples/multi_volume.py
	@echo "wrote: $$(ls examples/out/*.png | tr '\n' ' ')"

# The GPU crate's tests run one at a time: several Vulkan instances at once on Mesa's software
# driver (lavapipe, what CI has) slow each other down by 40x (20 s serial, 800 s parallel).
# GALLIVM_PERF=nopt: lavapipe compiles the compute shaders without LLVM's optimisation passes. On a
# machine whose Mesa shader cache is empty (a fresh CI machine) compiling them was most of the
# suite: 928 s, against 340 s with nopt (27 s with a warm cache either way); all pass both ways.
# It only touches Mesa's software drivers, not a real GPU. The Python suite's GPU tests (lavapipe in
# CI) compile the same shaders, so it runs with it too.
GPU_TEST_ENV := GALLIVM_PERF=nopt
# The wheel tests/test_packaging.py installs into a clean venv: built once here, on the target/ that
# `make install` compiled (the same cargo build, so only the packing runs).
WHEEL_DIR := $(abspath target/wheels)
wheel: install ## the wheel (maturin build --release) into target/wheels/
	$(VENV)/bin/maturin build --release --quiet -o $(WHEEL_DIR)

# napari's tests run in a process of their own: its viewer makes a Qt OpenGL (GLX) context, and
# VTK's offscreen (EGL/llvmpipe) renders in the same process afterwards came out several times
# too bright (46 comparisons failed after the rest of the suite). tests/vtk_reference.py refuses
# to render after such a context, naming the cause.
NAPARI_TESTS := tests/test_napari.py
PYTEST_REST := tests --doctest-modules python/voxray $(addprefix --ignore=,$(NAPARI_TESTS))

test: install wheel ## install, then run every Rust and Python test
	cargo test --workspace --release --exclude voxray-gpu
	$(GPU_TEST_ENV) cargo test -p voxray-gpu --release -- --test-threads=1
	$(GPU_TEST_ENV) VOXRAY_WHEEL_DIR=$(WHEEL_DIR) $(PY) -m pytest $(PYTEST_REST)
	$(GPU_TEST_ENV) $(PY) -m pytest $(NAPARI_TESTS)

test-rust: ## Rust tests only
	cargo test --workspace --release --exclude voxray-gpu
	$(GPU_TEST_ENV) cargo test -p voxray-gpu --release -- --test-threads=1

test-python: install wheel ## Python tests only
	$(GPU_TEST_ENV) VOXRAY_WHEEL_DIR=$(WHEEL_DIR) $(PY) -m pytest $(PYTEST_REST)
	$(GPU_TEST_ENV) $(PY) -m pytest $(NAPARI_TESTS)

bench: install ## CPU benchmark against VTK (prints ms/frame and ratios)
	$(PIP) install --quiet nilearn
	$(PY) bench/run.py --rounds 3

lint: $(VENV)/.deps ## clippy with warnings as errors, rustfmt check, no import cycle in the core, ruff, the docs build
	cargo clippy --workspace --all-targets -- -D warnings
	cargo fmt --all -- --check
	python3 scripts/check_core_cycles.py crates/voxray-core/src --lines-root crates
	$(VENV)/bin/ruff check python tests bench examples scripts
	$(MAKE) docs

# The user docs (docs/*.md) and the API reference from the docstrings (mkdocs.yml), warnings as errors.
docs: install ## build the docs and the API reference into site/ (mkdocs build --strict)
	$(VENV)/bin/mkdocs build --strict

fmt: ## format the Rust code
	cargo fmt --all

clean: ## remove build outputs and the venv
	cargo clean
	rm -rf $(VENV) examples/out site
