#!/usr/bin/env bash
# Does a normal, non-editable install run? Builds a wheel of this checkout, installs it into a fresh venv
# (torch first, as the Makefile does), then, from outside the checkout, renders a 2-frame recording of
# the bundled sample motion and runs `rgbddog predict` on it with the shipped model, prior and shape model.
#
#     scripts/check_wheel.sh [WORKDIR]        # default WORKDIR: a new temp folder; prints PASS or fails
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
WORK="${1:-$(mktemp -d)}"
PY="${PY:-python3}"
TORCH_PIN="${TORCH_PIN:-torch==2.13.0}"
mkdir -p "$WORK"
rm -rf "$WORK/wheel" "$WORK/venv" "$WORK/run"
"$PY" -m pip wheel --quiet --no-deps -w "$WORK/wheel" "$REPO"
WHEEL="$(ls "$WORK"/wheel/rgbddog-*.whl)"
echo "built $(basename "$WHEEL") ($(du -h "$WHEEL" | cut -f1))"
"$PY" -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install --quiet --upgrade pip
"$WORK/venv/bin/python" -m pip install --quiet "$TORCH_PIN"
"$WORK/venv/bin/python" -m pip install --quiet "$WHEEL"
mkdir -p "$WORK/run"
cp "$REPO/samples/corgi_walk03.bvh" "$WORK/run/"
cd "$WORK/run"                      # nothing of the checkout on the path from here on
"$WORK/venv/bin/python" - <<'PY'
import rgbddog, rgbddog.shipped as s
assert "site-packages" in rgbddog.__file__, rgbddog.__file__
for p in (s.network_path(), s.prior_path(), s.shape_model_path()):
    assert p.is_file() and "site-packages" in str(p), p
print("installed at", rgbddog.__file__)
PY
"$WORK/venv/bin/rgbddog" render --dog corgi --motion corgi_walk03.bvh --frames 0:10:5 --noise kinect_v2 \
    --cam-pose 60,20,2.5 --out rec
"$WORK/venv/bin/rgbddog" predict rec --out pred
"$WORK/venv/bin/rgbddog" evaluate --pred pred --gt rec/gt.csv
test "$(wc -l < pred/joints3d.csv)" -eq 3 && test -s pred/skeleton.bvh && test -s pred/animation.glb
echo "PASS: wheel install predicted $(($(wc -l < pred/joints3d.csv) - 1)) frames in $WORK/run/pred"
