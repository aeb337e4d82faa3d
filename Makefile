# Two-command quick start: `make demo`, `make test`. Each sets up .venv itself.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The CPU build of torch; pip finds it locally or on PyPI. GPU users: install your
# own torch into .venv first; pyproject accepts any torch 2.x.
TORCH_PIN ?= torch==2.13.0

.PHONY: demo test venv bench clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -c "import torch" 2>/dev/null || $(BIN)/python -m pip install --quiet $(TORCH_PIN)
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/rgbddog dog gallery --out out/gallery.png
	@echo "demo: wrote out/gallery.png (every breed preset, side view)"

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_body.py
	$(BIN)/python benchmarks/bench_shape.py

clean:
	rm -rf $(VENV) out
