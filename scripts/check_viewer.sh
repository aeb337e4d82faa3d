#!/usr/bin/env bash
# Does the `rgbddog view` page render in a real browser? Renders the bundled corgi sample (8 frames,
# Kinect noise), predicts it (no refinement), writes viewer.html, then opens it from file:// in headless
# Chromium (software WebGL, no network) and checks (1) the page's module ran to its first render
# (<body data-viewer="ready"> in the dumped DOM) and (2) the screenshot is not blank: the 3D area has
# pixel std > 8 and dog points (blue) and skeleton pixels (red..green) in it. Exits 1 on a failure.
#
#     scripts/check_viewer.sh                  # the sample; files in a temporary folder
#     scripts/check_viewer.sh OUT/viewer.html  # a page written by rgbddog view
#
# Needs chromium (Debian: apt-get install -y chromium). Env: CHROMIUM, PY, KEEP=dir (keep the files there).
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
PY="${PY:-$REPO/.venv/bin/python}"
[ -x "$PY" ] || PY=python3
CHROMIUM="${CHROMIUM:-$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)}"
[ -n "$CHROMIUM" ] || { echo "no chromium found (apt-get install -y chromium, or set CHROMIUM)"; exit 1; }
WORK="${KEEP:-$(mktemp -d)}"
mkdir -p "$WORK"
[ -n "${KEEP:-}" ] || trap 'rm -rf "$WORK"' EXIT

if [ $# -ge 1 ]; then
    HTML="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
else
    HTML="$WORK/viewer.html"
    "$PY" - "$WORK" "$REPO/samples/corgi_walk03.bvh" <<'PYEOF'
import sys, time
from pathlib import Path
import rgbddog
from rgbddog.cli import main
work, sample = Path(sys.argv[1]), sys.argv[2]
t = time.time()
main(["render", "--dog", "corgi", "--motion", sample, "--frames", "0:40:5", "--noise", "kinect_v2",
      "--cam-pose", "60,20,2.5", "--out", str(work / "rec")]) if not (work / "rec").is_dir() else None
rgbddog.predict(work / "rec", refine="none", flip=False, scales=(1.0,)).save(work / "pred")
try:
    main(["view", str(work / "pred"), "--recording", str(work / "rec"), "--out", str(work / "viewer.html")])
except SystemExit as e:
    if e.code:
        raise
print(f"sample page in {time.time() - t:.1f} s")
PYEOF
fi
FLAGS=(--headless --no-sandbox --disable-gpu --use-gl=swiftshader --enable-unsafe-swiftshader
       --window-size=1000,700 --virtual-time-budget=4000 --user-data-dir="$WORK/profile")
timeout 120 "$CHROMIUM" "${FLAGS[@]}" --dump-dom "file://$HTML" 2>/dev/null > "$WORK/dom.html" || true
timeout 120 "$CHROMIUM" "${FLAGS[@]}" --screenshot="$WORK/viewer.png" "file://$HTML" >/dev/null 2>&1 || true
"$PY" - "$WORK/dom.html" "$WORK/viewer.png" "$HTML" <<'PYEOF'
import os, sys
import numpy as np
from PIL import Image
dom, png, html = sys.argv[1:4]
ok = True
ready = 'data-viewer="ready"' in open(dom, errors="replace").read()
print(f"{html}: {os.path.getsize(html) / 1e6:.2f} MB; module ran to its first render: {ready}")
ok &= ready
if not os.path.isfile(png):
    sys.exit("no screenshot written")
a = np.asarray(Image.open(png).convert("RGB")).astype(int)
mid = a[120:640, 80:920]                       # the 3D area, clear of the text and the control bar
r, g, b = mid[..., 0], mid[..., 1], mid[..., 2]
blue = int(((b > r + 40) & (b > 150)).sum())                # dog points 0x7fb2ff
skel = int(((r > 150) & (g > 120) & (b < 110)).sum() + ((g > 150) & (r < 140) & (b < 110)).sum())
std = float(mid.std())
print(f"screenshot {a.shape[1]}x{a.shape[0]}: pixel std {std:.1f} (3D area), dog-point pixels {blue}, skeleton pixels {skel}")
ok &= std > 8 and blue > 200 and skel > 20
print("OK" if ok else "FAILED")
sys.exit(0 if ok else 1)
PYEOF
