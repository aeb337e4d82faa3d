#!/usr/bin/env bash
# Does our glTF pass the Khronos glTF validator? Installs the validator (npm package gltf-validator,
# needs node and npm) into a cache folder if it is not there, writes a sample animation.glb with
# rgbddog.io.gltf.write_glb (a beagle, 5 frames of its neutral pose with small random rotations,
# as `rgbddog predict --refine` writes it), validates it and prints the issue counts and codes.
# Exits 1 on any error or warning (infos and hints are printed, not failed on).
#
#     scripts/check_gltf.sh                 # the sample glb
#     scripts/check_gltf.sh OUT/animation.glb [...]    # files written by rgbddog predict
#
# Env: GLTF_VALIDATOR_DIR (default ~/.cache/rgbddog/gltf-validator), GLTF_VALIDATOR_VERSION, PY.
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
VERSION="${GLTF_VALIDATOR_VERSION:-2.0.0-dev.3.10}"
CACHE="${GLTF_VALIDATOR_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/rgbddog/gltf-validator}"
PY="${PY:-$REPO/.venv/bin/python}"
[ -x "$PY" ] || PY=python3

if [ ! -f "$CACHE/node_modules/gltf-validator/package.json" ]; then
    echo "installing gltf-validator@$VERSION into $CACHE"
    mkdir -p "$CACHE"
    [ -f "$CACHE/package.json" ] || echo '{"name": "rgbddog-gltf-check", "private": true}' > "$CACHE/package.json"
    npm install --silent --no-audit --no-fund --prefix "$CACHE" "gltf-validator@$VERSION" >/dev/null
fi
cat > "$CACHE/validate.js" <<'JS'
// node validate.js FILE... : a report per file; exit 1 if any has an error or a warning
const fs = require("fs");
const validator = require("gltf-validator");
const SEVERITY = ["error", "warning", "info", "hint"];
(async () => {
  let bad = 0;
  for (const file of process.argv.slice(2)) {
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {uri: file, maxIssues: 0});
    const i = report.issues;
    console.log(`${file}: validator ${report.validatorVersion}: ${i.numErrors} errors, ${i.numWarnings} warnings, `
                + `${i.numInfos} infos, ${i.numHints} hints`);
    const byCode = new Map();
    for (const m of i.messages) {
      const key = `${SEVERITY[m.severity]} ${m.code}`;
      if (!byCode.has(key)) byCode.set(key, {n: 0, first: m});
      byCode.get(key).n += 1;
    }
    for (const [key, {n, first}] of byCode)
      console.log(`  ${key} x${n}: ${first.message} (first at ${first.pointer || first.offset || "-"})`);
    if (i.numErrors + i.numWarnings > 0) bad += 1;
  }
  process.exit(bad ? 1 : 0);
})().catch((e) => { console.error(e); process.exit(2); });
JS

if [ "$#" -eq 0 ]; then
    TMP="$(mktemp -d)"
    trap 'rm -rf "$TMP"' EXIT
    "$PY" - "$TMP/sample.glb" <<'PY'
import sys
import numpy as np
from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset
from rgbddog.io.gltf import write_glb
dog = make_dog(preset("beagle"))
rng = np.random.default_rng(0)
T = 5
quats = dog.neutral_quats[None].repeat(T, 0) + rng.normal(0, 0.05, (T, 43, 4))
quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
root = np.array([[0.1, 0.2, 3.0]]) + rng.normal(0, 0.02, (T, 3))
write_glb(sys.argv[1], dog.vertices_common, dog.faces, dog.weights, dog.offsets, quats, root, np.zeros((T, 43, 3)), 1 / 30)
print("wrote a sample glb: beagle,", T, "frames")
PY
    set -- "$TMP/sample.glb"
fi
node "$CACHE/validate.js" "$@"
