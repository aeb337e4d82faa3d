#!/usr/bin/env bash
# Does the `rgbddog view` page render in a real browser? Renders the bundled corgi sample (8 frames,
# Kinect noise), predicts it (refine prior: the fitted dog's skinned mesh), writes viewer.html, then
# opens it from file:// in headless Chromium (software WebGL, no network) and checks:
#   1. the page's module ran to its first render with no error: <body data-viewer="ready"> in the dumped
#      DOM (the page writes "error: ..." there on an uncaught error or a console.error), and no console
#      line from the page mentions an error;
#   2. the screenshot of frame 0 (URL hash #frame=0) is not blank: the 3D area has pixel std > 8, dog
#      points (blue), skeleton pixels (red..green) and, when the page has a mesh (data-mesh="on"), mesh
#      pixels (lilac); a page without one must show none;
#   3. the screenshot of frame index FRAME (default 5; #frame=5) differs from frame 0's.
# Exits 1 on a failure.
#
#     scripts/check_viewer.sh                  # the sample; files in a temporary folder
#     scripts/check_viewer.sh OUT/viewer.html  # a page written by rgbddog view
#
# Needs chromium (Debian: apt-get install -y chromium). Env: CHROMIUM, PY, FRAME, KEEP=dir (keep the files
# there: dom.html, console.txt, frame0.png, frameN.png).
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
PY="${PY:-$REPO/.venv/bin/python}"
[ -x "$PY" ] || PY=python3
CHROMIUM="${CHROMIUM:-$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)}"
[ -n "$CHROMIUM" ] || { echo "no chromium found (apt-get install -y chromium, or set CHROMIUM)"; exit 1; }
FRAME="${FRAME:-5}"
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
rgbddog.predict(work / "rec", refine="prior", flip=False, scales=(1.0,)).save(work / "pred", overlays=False, meshes=False)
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
timeout 120 "$CHROMIUM" "${FLAGS[@]}" --enable-logging=stderr --v=0 --dump-dom "file://$HTML#frame=0" \
    2> "$WORK/console.txt" > "$WORK/dom.html" || true
for k in 0 "$FRAME"; do
    timeout 120 "$CHROMIUM" "${FLAGS[@]}" --screenshot="$WORK/frame$k.png" "file://$HTML#frame=$k" >/dev/null 2>&1 || true
done
"$PY" - "$WORK" "$HTML" "$FRAME" <<'PYEOF'
import os, re, sys
import numpy as np
from PIL import Image
work, html, frame = sys.argv[1], sys.argv[2], sys.argv[3]
dom = open(os.path.join(work, "dom.html"), errors="replace").read()
body = dict(re.findall(r'data-(\w+)="([^"]*)"', (re.search(r"<body[^>]*>", dom) or [""])[0]))
# the page's console lines (Chromium logs them all as INFO:CONSOLE): an error names itself
console = [ln for ln in open(os.path.join(work, "console.txt"), errors="replace") if ":CONSOLE" in ln]
errors = [ln.strip() for ln in console if re.search(r"uncaught|error|exception", ln, re.I)]
print(f"{html}: {os.path.getsize(html) / 1e6:.2f} MB; page status {body.get('viewer', 'none')!r}, frame "
      f"{body.get('frame')}, mesh {body.get('mesh')}; {len(console)} console lines, {len(errors)} errors")
for ln in errors[:5]:
    print("  console:", ln[:300])
ok = body.get("viewer") == "ready" and body.get("frame") == "0" and not errors


def shot(k):
    path = os.path.join(work, f"frame{k}.png")
    if not os.path.isfile(path):
        sys.exit(f"no screenshot of frame {k} written")
    return np.asarray(Image.open(path).convert("RGB")).astype(int)[120:640, 80:920]   # the 3D area


a, b = shot(0), shot(frame)
r, g, bl = a[..., 0], a[..., 1], a[..., 2]
blue = int(((bl > r + 40) & (bl > 150)).sum())                 # dog points 0x7fb2ff
skel = int(((r > 150) & (g > 120) & (bl < 110)).sum() + ((g > 150) & (r < 140) & (bl < 110)).sum())
mesh = int(((r > g + 10) & (bl > g + 20) & (bl > 80) & ~((bl > r + 40) & (bl > 150))).sum())   # lilac 0xa98bd1
changed = float((np.abs(a - b).max(-1) > 30).mean())
std = float(a.std())
print(f"frame 0: pixel std {std:.1f} (3D area), dog-point pixels {blue}, skeleton pixels {skel}, mesh pixels {mesh}; "
      f"frame {frame}: {100 * changed:.2f}% of the pixels differ from frame 0")
want_mesh = mesh > 1000 if body.get("mesh") == "on" else mesh < 100
ok &= std > 8 and blue > 200 and skel > 20 and want_mesh and changed > 0.002
print("OK" if ok else "FAILED")
sys.exit(0 if ok else 1)
PYEOF
