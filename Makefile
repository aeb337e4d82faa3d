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

# The main job on bundled defaults: a corgi walking (a dog and a capture clip the shipped model never
# saw) rendered as a noisy Kinect v2 recording, then 3D joints predicted, refined (pose prior, estimated
# shape, mesh alignment) and scored against the truth, the network alone beside the refined result.
demo: $(STAMP)
	$(BIN)/rgbddog render --dog corgi --motion samples/corgi_walk03.bvh --noise kinect_v2 --cam-pose 60,20,2.5 --out out/demo/recording
	$(BIN)/rgbddog predict out/demo/recording --out out/demo/prediction --video overlay.gif --overwrite
	$(BIN)/rgbddog evaluate --pred out/demo/prediction --gt out/demo/recording/gt.csv --name corgi
	$(BIN)/rgbddog dog gallery --out out/gallery.png
	@echo "demo: in out/demo/prediction/: joints3d.csv (refined; camera frame, metres), joints3d_network.csv, skeleton.bvh, animation.glb, meshes/*.obj, overlays/, contact_sheet.png, overlay.gif, metrics.json; breed gallery in out/gallery.png"

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_body.py
	$(BIN)/python benchmarks/bench_shape.py
	$(BIN)/python benchmarks/bench_network.py --speed
	@echo "accuracy and refinement benchmarks need a generated test set: see docs/benchmarks.md"

clean:
	rm -rf $(VENV) out
