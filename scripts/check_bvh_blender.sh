#!/usr/bin/env bash
# Does Blender read our skeleton.bvh as we mean it? Makes a separate venv with bpy (Blender as a Python
# module, PyPI; about 1 GB, wheels for one Python version each: bpy 4.x-5.0 are cp311), then runs
# benchmarks/bench_bvh_blender.py: bone heads after Blender's BVH import vs joints3d.csv, within 1 mm,
# and the scene fps vs the recording's. Exits with the benchmark's status (1: over 1 mm or wrong fps).
#
#     scripts/check_bvh_blender.sh                # renders + predicts the demo clip into a temp folder (~1 min)
#     scripts/check_bvh_blender.sh PRED_DIR [REC_DIR] [bench args...]   # a `rgbddog predict` folder
#
# Env: BPY_VENV (default ~/.cache/rgbddog/bpy-venv), BPY_VERSION (default 5.0.1), PYTHON (for the venv,
# default python3; must match a bpy wheel), RGBDDOG (default .venv/bin/rgbddog).
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
VENV="${BPY_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/rgbddog/bpy-venv}"
VERSION="${BPY_VERSION:-5.0.1}"
RGBDDOG="${RGBDDOG:-$REPO/.venv/bin/rgbddog}"

if ! "$VENV/bin/python" -c "import bpy, numpy" 2>/dev/null; then
    echo "installing bpy==$VERSION and numpy into $VENV"
    "${PYTHON:-python3}" -m venv "$VENV"
    "$VENV/bin/pip" install --quiet "bpy==$VERSION" numpy
fi

if [ "$#" -eq 0 ]; then
    TMP="$(mktemp -d)"
    trap 'rm -rf "$TMP"' EXIT
    "$RGBDDOG" render --dog corgi --motion "$REPO/samples/corgi_walk03.bvh" --noise kinect_v2 \
        --cam-pose 60,20,2.5 --out "$TMP/recording"
    "$RGBDDOG" predict "$TMP/recording" --out "$TMP/prediction"
    set -- "$TMP/prediction" "$TMP/recording"
fi
PRED="$1"; shift
ARGS=()
if [ "$#" -gt 0 ] && [ -f "$1/intrinsics.json" ]; then ARGS=(--recording "$1"); shift; fi
rc=0
"$VENV/bin/python" "$REPO/benchmarks/bench_bvh_blender.py" "$PRED" "${ARGS[@]}" "$@" || rc=$?
exit $rc   # (not exec: the EXIT trap removes the temp folder)
