# The commands everyone uses (developers, hooks and CI alike). `make help` lists them.
SHELL := /bin/bash
.DEFAULT_GOAL := help
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
DATA ?= $(abspath ../shared/data)
export VOXRAY_DATA := $(DATA)

.PHONY: help install system-deps demo test test-rust test-python bench lint fmt clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*## "}; {printf "  make %-12s %s\n", $$1, $$2}'

system-deps: ## system packages (EGL/Mesa for the VTK reference renders, Mesa Vulkan)
	bash scripts/system-deps.sh

$(VENV)/.deps: pyproject.toml
	python3 -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet "maturin>=1.5,<2" numpy SimpleITK matplotlib pillow typer pytest "vtk>=9.3" scikit-image pyvista
	touch $@

install: system-deps $(VENV)/.deps ## build the Rust extension (release) into the venv
	$(VENV)/bin/maturin develop --release --quiet --manifest-path crates/voxray-py/Cargo.toml

demo: install ## install, then render the bundled examples to PNGs under examples/out/
	$(PY) examples/frog_labels.py
	$(PY) examples/ct_head.py
	@echo "wrote: $$(ls examples/out/*.png | tr '\n' ' ')"

test: install ## install, then run every Rust and Python test
	cargo test --workspace --release
	$(PY) -m pytest tests

test-rust: ## Rust tests only
	cargo test --workspace --release

test-python: install ## Python tests only
	$(PY) -m pytest tests

bench: install ## CPU benchmark against VTK (prints ms/frame and ratios)
	$(PIP) install --quiet nilearn
	$(PY) bench/run.py

lint: ## clippy with warnings as errors, and rustfmt check
	cargo clippy --workspace --all-targets -- -D warnings
	cargo fmt --all -- --check

fmt: ## format the Rust code
	cargo fmt --all

clean: ## remove build outputs and the venv
	cargo clean
	rm -rf $(VENV) examples/out
