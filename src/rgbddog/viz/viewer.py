"""A self-contained 3D viewer: one HTML file with the predicted skeleton (coloured by confidence) and,
given the recording, its depth point cloud, per frame; play/pause, a frame slider, orbit controls.

three.js (package data `assets/three.module.min.js`, MIT, its licence header kept) is inlined into the
page as text and imported from a blob URL, so the file opens from file:// with no server and no
network. Data is JSON in the page: points as int16 millimetres, joints as float32, base64-encoded.
Coordinates are the camera frame (x right, y down, z forward), shown with y up (x, -y, -z).
"""
from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np

from ..body.skeleton import JOINT_NAMES, PARENTS
from ..camera import back_project
from ..errors import InputError
from ..files import atomic_write_text
from ..io.joints_csv import read_joints3d
from ..shipped import asset_path

THREE_JS = "three.module.min.js"
DOG_POINTS = 4000         # at most this many dog points per frame (random subset)
BACKGROUND_STEP = 8       # background: every 8th pixel in both directions


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a).tobytes()).decode("ascii")


def frame_points(depth_mm: np.ndarray, mask: np.ndarray, cam, dog_points: int = DOG_POINTS,
                 background_step: int = BACKGROUND_STEP, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """One depth frame -> (dog (N, 3), background (M, 3)) camera points in int16 millimetres: the masked
    pixels (a random subset of at most dog_points) and a regular sparse grid of the other valid ones."""
    h, w = depth_mm.shape
    valid = depth_mm > 0
    vv, uu = np.nonzero(valid & mask)
    if len(vv) > dog_points:
        keep = np.sort(np.random.default_rng(seed).choice(len(vv), dog_points, replace=False))
        vv, uu = vv[keep], uu[keep]
    grid = np.zeros((h, w), bool)
    grid[::background_step, ::background_step] = True
    bv, bu = np.nonzero(valid & ~mask & grid)

    def pts(v, u):
        p = back_project(u, v, depth_mm[v, u].astype(np.float64), cam.fx, cam.fy, cam.cx, cam.cy)
        return np.clip(np.rint(p.reshape(-1, 3)), -32767, 32767).astype("<i2")
    return pts(vv, uu), pts(bv, bu)


def viewer_data(pred_dir: str | Path, recording: str | Path | None = None) -> dict:
    """The page's data: frames, joints (float32 metres), scores, parents and, with a recording, points."""
    pred_dir = Path(pred_dir)
    path = pred_dir / "joints3d.csv"
    if not path.is_file():
        raise InputError(f"'{pred_dir}' has no joints3d.csv: give a folder written by rgbddog predict")
    frames, joints, scores = read_joints3d(path)
    finite = np.isfinite(joints).all(-1)
    joints = np.where(finite[..., None], joints, 0.0)
    data = {"frames": [int(f) for f in frames], "names": list(JOINT_NAMES), "parents": [int(p) for p in PARENTS],
            "joints": _b64(joints.astype("<f4")), "valid": _b64(finite.astype(np.uint8)),
            "scores": _b64(np.nan_to_num(scores, nan=0.0).astype("<f4")), "points": None}
    if recording is not None:
        from ..io.recording import read_recording
        rec = read_recording(recording)
        index = {int(f): k for k, f in enumerate(rec.frames)}
        missing = [int(f) for f in frames if int(f) not in index]
        if missing:
            raise InputError(f"recording '{recording}' lacks {len(missing)} of the {len(frames)} predicted frames "
                             f"(first {missing[0]}): is it the recording PRED was predicted from?")
        dog, bg = [], []
        for f in frames:
            k = index[int(f)]
            d, b = frame_points(rec.depth_mm[k], rec.masks[k] if rec.has_mask[k] else np.zeros_like(rec.masks[k]),
                                rec.cam, seed=int(f))
            dog.append(_b64(d))
            bg.append(_b64(b))
        data["points"] = {"dog": dog, "background": bg}
    fps = rec.fps if recording is not None else None
    data["fps"] = float(fps) if fps else 10.0
    return data


def viewer_html(pred_dir: str | Path, recording: str | Path | None = None, title: str | None = None) -> str:
    """The whole page as one string (three.js and the data inlined)."""
    data = viewer_data(pred_dir, recording)
    three = asset_path(THREE_JS).read_text(encoding="utf-8")
    if "</script" in three.lower():                       # cannot happen with the shipped file; guard anyway
        raise InputError(f"{THREE_JS} contains '</script' and cannot be inlined")
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    title = title or f"rgbddog: {Path(pred_dir).name}"
    return (_PAGE.replace("@TITLE@", _html_escape(title)).replace("@DATA@", payload)
            .replace("@THREE@", three).replace("@SCENE@", _SCENE))


def write_viewer(pred_dir: str | Path, out: str | Path, recording: str | Path | None = None) -> Path:
    """Write the viewer page atomically; returns its path."""
    if not str(out).lower().endswith((".html", ".htm")):
        raise InputError(f"--out '{out}' must end in .html")
    return atomic_write_text(out, viewer_html(pred_dir, recording))


def _html_escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>@TITLE@</title>
<style>
html,body{margin:0;height:100%;overflow:hidden;background:#1b1d22;color:#ddd;font:13px sans-serif}
#view{position:absolute;inset:0}
#bar{position:absolute;left:0;right:0;bottom:0;padding:8px 12px;background:rgba(0,0,0,.55);display:flex;gap:10px;align-items:center}
#slider{flex:1}
#info{position:absolute;left:12px;top:8px;line-height:1.5;pointer-events:none}
.key{display:inline-block;width:90px;height:8px;background:linear-gradient(90deg,#e03020,#e0c020,#30c040);vertical-align:middle}
button{min-width:64px}
</style></head><body>
<div id="view"></div>
<div id="info"><b>@TITLE@</b><br><span id="label"></span><br>score <span class="key"></span> 0 .. 1<br>
drag: rotate, wheel: zoom, right-drag: pan, space: play/pause</div>
<div id="bar"><button id="play">pause</button><input id="slider" type="range" min="0" value="0" step="1"><span id="num"></span></div>
<script id="rgbddog-data" type="application/json">@DATA@</script>
<script id="three-src" type="text/plain">@THREE@</script>
<script type="module">
@SCENE@
</script>
</body></html>
"""

_SCENE = r"""
const src = document.getElementById('three-src').textContent;
const THREE = await import(URL.createObjectURL(new Blob([src], {type: 'text/javascript'})));
const D = JSON.parse(document.getElementById('rgbddog-data').textContent);
function bytes(b64) { const s = atob(b64), a = new Uint8Array(s.length); for (let i = 0; i < s.length; i++) a[i] = s.charCodeAt(i); return a.buffer; }
const F = D.frames.length, J = D.parents.length;
const joints = new Float32Array(bytes(D.joints)), scores = new Float32Array(bytes(D.scores)), valid = new Uint8Array(bytes(D.valid));
const pts = D.points ? {dog: D.points.dog.map(b => new Int16Array(bytes(b))), bg: D.points.background.map(b => new Int16Array(bytes(b)))} : null;
// camera frame (x right, y down, z forward) -> y up
function toView(src, scale) { const out = new Float32Array(src.length); for (let i = 0; i < src.length; i += 3) { out[i] = src[i] * scale; out[i + 1] = -src[i + 1] * scale; out[i + 2] = -src[i + 2] * scale; } return out; }
const jv = toView(joints, 1);
function scoreColor(s, out, o) { s = Math.max(0, Math.min(1, s)); // red -> yellow -> green
  if (s < 0.5) { out[o] = 0.88; out[o + 1] = 0.19 + 1.2 * s * 0.78; out[o + 2] = 0.13; } else { out[o] = 0.88 - (s - 0.5) * 1.6; out[o + 1] = 0.75 + (s - 0.5) * 0.2; out[o + 2] = 0.13 + (s - 0.5) * 0.3; } }

const view = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({antialias: true, preserveDrawingBuffer: true});
renderer.setPixelRatio(window.devicePixelRatio || 1);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x1b1d22);
const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 100);

// skeleton: bones as line segments, joints as points, both coloured by score
const nb = J - 1;
const boneGeo = new THREE.BufferGeometry();
boneGeo.setAttribute('position', new THREE.BufferAttribute(new Float32Array(nb * 6), 3));
boneGeo.setAttribute('color', new THREE.BufferAttribute(new Float32Array(nb * 6), 3));
const bones = new THREE.LineSegments(boneGeo, new THREE.LineBasicMaterial({vertexColors: true}));
const jointGeo = new THREE.BufferGeometry();
jointGeo.setAttribute('position', new THREE.BufferAttribute(new Float32Array(J * 3), 3));
jointGeo.setAttribute('color', new THREE.BufferAttribute(new Float32Array(J * 3), 3));
const jointPts = new THREE.Points(jointGeo, new THREE.PointsMaterial({size: 0.025, vertexColors: true, depthTest: false}));
bones.material.depthTest = false; bones.renderOrder = 2; jointPts.renderOrder = 3;
scene.add(bones, jointPts);

const dogGeo = new THREE.BufferGeometry(), bgGeo = new THREE.BufferGeometry();
const dogCloud = new THREE.Points(dogGeo, new THREE.PointsMaterial({size: 0.008, color: 0x7fb2ff}));
const bgCloud = new THREE.Points(bgGeo, new THREE.PointsMaterial({size: 0.012, color: 0x707780}));
if (pts) scene.add(dogCloud, bgCloud);
scene.add(new THREE.AxesHelper(0.1));

// orbit target: the median joint over all frames
function median(a) { a = a.slice().sort((x, y) => x - y); return a.length ? a[a.length >> 1] : 0; }
const cs = [[], [], []];
for (let k = 0; k < F * J; k++) if (valid[k]) for (let c = 0; c < 3; c++) cs[c].push(jv[3 * k + c]);
const target = new THREE.Vector3(median(cs[0]), median(cs[1]), median(cs[2]));
// start at the depth camera (origin), looking at the dog, then orbit from there
let radius = Math.max(Math.min(target.length(), 1.6), 0.5), theta = Math.atan2(-target.x, -target.z), phi = Math.acos(Math.max(-1, Math.min(1, -target.y / radius)));
function placeCamera() { const sp = Math.sin(phi);
  camera.position.set(target.x + radius * sp * Math.sin(theta), target.y + radius * Math.cos(phi), target.z + radius * sp * Math.cos(theta));
  camera.lookAt(target); }
placeCamera();
let drag = null;
renderer.domElement.addEventListener('contextmenu', e => e.preventDefault());
renderer.domElement.addEventListener('pointerdown', e => { drag = {x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey}; renderer.domElement.setPointerCapture(e.pointerId); });
renderer.domElement.addEventListener('pointerup', e => { drag = null; });
renderer.domElement.addEventListener('pointermove', e => { if (!drag) return;
  const dx = e.clientX - drag.x, dy = e.clientY - drag.y; drag.x = e.clientX; drag.y = e.clientY;
  if (drag.pan) { const s = radius * 0.0015, right = new THREE.Vector3(), up = new THREE.Vector3();
    camera.matrixWorld.extractBasis(right, up, new THREE.Vector3());
    target.addScaledVector(right, -dx * s).addScaledVector(up, dy * s); }
  else { theta -= dx * 0.008; phi = Math.max(0.05, Math.min(Math.PI - 0.05, phi - dy * 0.008)); }
  placeCamera(); });
renderer.domElement.addEventListener('wheel', e => { e.preventDefault(); radius = Math.max(0.1, Math.min(50, radius * Math.exp(e.deltaY * 0.001))); placeCamera(); }, {passive: false});

function setCloud(geo, arr) { geo.setAttribute('position', new THREE.BufferAttribute(toView(arr, 0.001), 3)); geo.computeBoundingSphere(); }
const slider = document.getElementById('slider'), num = document.getElementById('num'), label = document.getElementById('label');
slider.max = String(F - 1);
let cur = -1;
function showFrame(k) { cur = k;
  const bp = boneGeo.attributes.position.array, bc = boneGeo.attributes.color.array, jp = jointGeo.attributes.position.array, jc = jointGeo.attributes.color.array;
  let mean = 0, n = 0;
  for (let j = 0; j < J; j++) { const o = 3 * (k * J + j), ok = valid[k * J + j];
    for (let c = 0; c < 3; c++) jp[3 * j + c] = ok ? jv[o + c] : NaN;
    scoreColor(scores[k * J + j], jc, 3 * j); mean += scores[k * J + j]; n++; }
  for (let j = 1; j < J; j++) { const p = D.parents[j], o = 6 * (j - 1);
    for (let c = 0; c < 3; c++) { bp[o + c] = jp[3 * p + c]; bp[o + 3 + c] = jp[3 * j + c]; bc[o + c] = jc[3 * j + c]; bc[o + 3 + c] = jc[3 * j + c]; } }
  boneGeo.attributes.position.needsUpdate = true; boneGeo.attributes.color.needsUpdate = true;
  jointGeo.attributes.position.needsUpdate = true; jointGeo.attributes.color.needsUpdate = true;
  if (pts) { setCloud(dogGeo, pts.dog[k]); setCloud(bgGeo, pts.bg[k]); }
  slider.value = String(k); num.textContent = `${k + 1}/${F}`;
  label.textContent = `frame ${D.frames[k]}, mean score ${(mean / Math.max(n, 1)).toFixed(2)}` + (pts ? `, ${pts.dog[k].length / 3} dog points` : ', no recording');
}
let playing = F > 1, last = performance.now(), acc = 0;
const playBtn = document.getElementById('play');
function setPlaying(p) { playing = p; playBtn.textContent = p ? 'pause' : 'play'; }
setPlaying(playing);
playBtn.addEventListener('click', () => setPlaying(!playing));
slider.addEventListener('input', () => { setPlaying(false); showFrame(parseInt(slider.value)); });
window.addEventListener('keydown', e => { if (e.code === 'Space') { e.preventDefault(); setPlaying(!playing); }
  else if (e.code === 'ArrowRight') { setPlaying(false); showFrame((cur + 1) % F); } else if (e.code === 'ArrowLeft') { setPlaying(false); showFrame((cur + F - 1) % F); } });
function resize() { const w = view.clientWidth || window.innerWidth, h = view.clientHeight || window.innerHeight; renderer.setSize(w, h); camera.aspect = w / h; camera.updateProjectionMatrix(); }
window.addEventListener('resize', resize); resize();
showFrame(0);
function tick(now) { if (playing) { acc += now - last; const step = 1000 / D.fps; if (acc >= step) { acc %= step; showFrame((cur + 1) % F); } } last = now;
  renderer.render(scene, camera); requestAnimationFrame(tick); }
renderer.render(scene, camera);
document.body.dataset.viewer = 'ready';   // scripts/check_viewer.sh looks for this
requestAnimationFrame(tick);
"""
