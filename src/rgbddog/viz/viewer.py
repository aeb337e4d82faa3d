"""A self-contained 3D viewer: one HTML file with the predicted skeleton (coloured by confidence), the
fitted dog's skinned mesh (predictions with a refinement) and, given the recording, its depth point
cloud, per frame; play/pause, a frame slider, orbit controls, checkboxes for mesh / cloud / skeleton.

three.js (package data `assets/three.module.min.js`, MIT, its licence header kept) is inlined into the
page as text and imported from a blob URL, so the file opens from file:// with no server and no
network. Data is JSON in the page: points as int16 millimetres, joints as float32, base64-encoded.
Coordinates are the camera frame (x right, y down, z forward), shown with y up (x, -y, -z).

The mesh is read from PRED/animation.glb, the skinned dog io.gltf writes (rest mesh, top-4 joints and
weights, inverse bind matrices, per-frame local rotations and translations); the page skins it on the
GPU with three.js SkinnedMesh, its skeleton under the same 180-degree turn about x as the points, so
the glb's world node (the floor frame or the turn) is not used and mesh, joints and cloud share the
camera frame. Frames the refinement flagged (joints3d.csv `flagged`) hide the mesh.

Test hooks (scripts/check_viewer.sh): `<body data-viewer>` is "ready" after the first render or
"error: ..." after an uncaught error or a console.error; data-frame is the frame shown, data-mesh
"on" or "none"; a URL hash `#frame=K` shows frame index K (0-based) paused.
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
from ..io.joints_csv import read_table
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


def read_glb(path: Path) -> tuple[dict, bytes]:
    """A binary glTF file -> (its JSON document, its BIN chunk); InputError if it is not one."""
    data = Path(path).read_bytes()
    if len(data) < 28 or data[:4] != b"glTF":
        raise InputError(f"'{path}' is not a binary glTF (.glb) file")
    n_json = int.from_bytes(data[12:16], "little")
    try:
        doc = json.loads(data[20:20 + n_json])
    except ValueError:
        raise InputError(f"'{path}' is a damaged binary glTF file: its JSON chunk does not parse") from None
    n_bin = int.from_bytes(data[20 + n_json:24 + n_json], "little")
    return doc, data[28 + n_json:28 + n_json + n_bin]


def glb_accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    """Accessor `index` of a glb as stored -> (count, components) array (float32, uint16 or uint32)."""
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
    dtype = {5126: "<f4", 5123: "<u2", 5125: "<u4"}[acc["componentType"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return np.frombuffer(binary, dtype, acc["count"] * width, start).reshape(acc["count"], width)


def quantised_weights(weights: np.ndarray) -> np.ndarray:
    """(V, 4) skin weights, rows summing to 1 -> uint8 rows summing to exactly 255 (the largest absorbs
    the rounding), so that three.js's normalised weights still sum to 1 and do not pull the mesh to the origin."""
    q = np.rint(np.asarray(weights, np.float64) * 255).astype(np.int64)
    rows = np.arange(len(q))
    top = np.argmax(q, axis=1)
    q[rows, top] += 255 - q.sum(1)
    return q.astype(np.uint8)


def _glb_animation(doc: dict, get, nodes: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The glb's one animation sampled at its keys -> (rotations (T, J, 4) x, y, z, w; translations (T, J, 3))
    of the joint nodes `nodes`, float32 as stored."""
    anim = doc["animations"][0]
    local = {(c["target"]["node"], c["target"]["path"]): get(anim["samplers"][c["sampler"]]["output"])
             for c in anim["channels"]}
    return (np.stack([local[(n, "rotation")] for n in nodes], 1),
            np.stack([local[(n, "translation")] for n in nodes], 1))


def _glb_dog(doc: dict, binary: bytes) -> tuple[np.ndarray, ...]:
    """io.gltf's skinned dog -> (rest vertices (V, 3), faces (F*3, 1), joints (V, 4), weights (V, 4), inverse
    bind matrices (43, 16), rotations (T, 43, 4), translations (T, 43, 3)), as stored; KeyError if the
    file is not that (e.g. other joints)."""
    get = lambda i: glb_accessor(doc, binary, i)
    skin, prim = doc["skins"][0], doc["meshes"][0]["primitives"][0]
    nodes, attrs = skin["joints"], prim["attributes"]
    if [doc["nodes"][n].get("name") for n in nodes] != list(JOINT_NAMES):
        raise KeyError("joint names")
    return (*(get(i) for i in (attrs["POSITION"], prim["indices"], attrs["JOINTS_0"], attrs["WEIGHTS_0"],
                               skin["inverseBindMatrices"])), *_glb_animation(doc, get, nodes))


def skin_data(pred_dir: Path, n_frames: int, fitted: np.ndarray) -> dict | None:
    """PRED/animation.glb -> the page's mesh (None when there is none): vertices (V, 3) float32 rest mesh,
    faces (F, 3) uint16/uint32, joints/weights (V, 4) uint8 (top 4), ibm (43, 16) float32 inverse bind
    matrices (column-major), rot (T, 43, 4) float32 local rotations (x, y, z, w) and pos (T, 43, 3)
    local translations (the root's: its camera-frame position, m), fitted (T,) uint8 frames to show."""
    path = pred_dir / "animation.glb"
    if not path.is_file():
        return None
    doc, binary = read_glb(path)
    try:
        verts, faces, joints, weights, ibm, rot, pos = _glb_dog(doc, binary)
    except (KeyError, IndexError, TypeError, ValueError):
        raise InputError(f"'{path}' is not the animated {len(JOINT_NAMES)}-joint dog rgbddog predict writes") from None
    if len(rot) != n_frames:
        raise InputError(f"'{path}' has {len(rot)} frames but joints3d.csv {n_frames}: "
                         "are they from the same prediction?")
    return {"vertices": _b64(verts.astype("<f4")), "index32": len(verts) >= 65536,
            "faces": _b64(faces.astype("<u2" if len(verts) < 65536 else "<u4")),
            "joints": _b64(joints.astype(np.uint8)), "weights": _b64(quantised_weights(weights)),
            "ibm": _b64(ibm.astype("<f4")), "rot": _b64(rot.astype("<f4")), "pos": _b64(pos.astype("<f4")),
            "fitted": _b64(np.asarray(fitted, np.uint8))}


def viewer_data(pred_dir: str | Path, recording: str | Path | None = None) -> dict:
    """The page's data: frames, joints (float32 metres), scores, parents, the skinned mesh (`skin_data`, None
    without animation.glb) and, with a recording, points."""
    pred_dir = Path(pred_dir)
    path = pred_dir / "joints3d.csv"
    if not path.is_file():
        raise InputError(f"'{pred_dir}' has no joints3d.csv: give a folder written by rgbddog predict")
    table = read_table(path, ["frame"], ("x", "y", "z", "score"))
    frames, scores = table["frame"].astype(int), table["score"]
    joints = np.stack([table["x"], table["y"], table["z"]], -1)
    fitted = table["flagged"] == 0 if "flagged" in table else np.ones(len(frames), bool)
    finite = np.isfinite(joints).all(-1)
    joints = np.where(finite[..., None], joints, 0.0)
    data = {"frames": [int(f) for f in frames], "names": list(JOINT_NAMES), "parents": [int(p) for p in PARENTS],
            "joints": _b64(joints.astype("<f4")), "valid": _b64(finite.astype(np.uint8)),
            "scores": _b64(np.nan_to_num(scores, nan=0.0).astype("<f4")), "points": None,
            "skin": skin_data(pred_dir, len(frames), fitted)}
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
#error{color:#ff7060}
</style></head><body>
<script>
// test hook: any uncaught error or console.error marks the page (scripts/check_viewer.sh reads the DOM)
function rgbddogFail(msg) { document.body.dataset.viewer = 'error: ' + msg;
  const e = document.getElementById('error'); if (e) e.textContent = 'error: ' + msg; }
window.addEventListener('error', e => rgbddogFail(e.message || String(e)));
window.addEventListener('unhandledrejection', e => rgbddogFail(String(e.reason)));
const rgbddogConsoleError = console.error.bind(console);
console.error = (...a) => { rgbddogFail(a.map(String).join(' ')); rgbddogConsoleError(...a); };
</script>
<div id="view"></div>
<div id="info"><b>@TITLE@</b><br><span id="label"></span><br><span id="note"></span><div id="error"></div>score <span class="key"></span> 0 .. 1<br>
drag: rotate, wheel: zoom, right-drag: pan, space: play/pause</div>
<div id="bar"><button id="play">pause</button><input id="slider" type="range" min="0" value="0" step="1"><span id="num"></span>
<label><input type="checkbox" id="show-mesh" checked> mesh</label><label><input type="checkbox" id="show-cloud" checked> cloud</label><label><input type="checkbox" id="show-skeleton" checked> skeleton</label></div>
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
for (const m of [bones.material, jointPts.material]) { m.depthTest = false; m.transparent = true; }  // drawn after the (transparent) mesh
bones.renderOrder = 2; jointPts.renderOrder = 3;
scene.add(bones, jointPts);

const dogGeo = new THREE.BufferGeometry(), bgGeo = new THREE.BufferGeometry();
const dogCloud = new THREE.Points(dogGeo, new THREE.PointsMaterial({size: 0.008, color: 0x7fb2ff}));
const bgCloud = new THREE.Points(bgGeo, new THREE.PointsMaterial({size: 0.012, color: 0x707780}));
if (pts) scene.add(dogCloud, bgCloud);
scene.add(new THREE.AxesHelper(0.1));

// the fitted dog: animation.glb's rest mesh skinned on the GPU by 43 bones (local rotations and translations
// per frame), the bones under the turn (x, y, z) -> (x, -y, -z) that toView applies to joints and points
function skinnedDog(S) {
  const geo = new THREE.BufferGeometry();
  geo.setAttribute('position', new THREE.BufferAttribute(new Float32Array(bytes(S.vertices)), 3));
  geo.setIndex(new THREE.BufferAttribute(S.index32 ? new Uint32Array(bytes(S.faces)) : new Uint16Array(bytes(S.faces)), 1));
  geo.setAttribute('skinIndex', new THREE.BufferAttribute(new Uint8Array(bytes(S.joints)), 4));
  geo.setAttribute('skinWeight', new THREE.BufferAttribute(new Uint8Array(bytes(S.weights)), 4, true));  // rows sum to 255
  geo.computeVertexNormals();
  const ibm = new Float32Array(bytes(S.ibm)), bones = [], inverses = [], turn = new THREE.Group();
  turn.rotation.x = Math.PI;
  for (let j = 0; j < J; j++) { const b = new THREE.Bone(); b.name = D.names[j]; bones.push(b);
    (D.parents[j] < 0 ? turn : bones[D.parents[j]]).add(b); inverses.push(new THREE.Matrix4().fromArray(ibm, 16 * j)); }
  const mesh = new THREE.SkinnedMesh(geo, new THREE.MeshLambertMaterial({color: 0xa98bd1, transparent: true, opacity: 0.8}));
  mesh.frustumCulled = false;                 // its bounding sphere would be the rest pose's
  mesh.bind(new THREE.Skeleton(bones, inverses), new THREE.Matrix4());
  scene.add(turn, mesh);
  return {mesh, bones, nv: geo.attributes.position.count, rot: new Float32Array(bytes(S.rot)), pos: new Float32Array(bytes(S.pos)), fitted: new Uint8Array(bytes(S.fitted))};
}
const dog = D.skin ? skinnedDog(D.skin) : null;
scene.add(camera, new THREE.HemisphereLight(0xffffff, 0x505058, 2.6));
const sun = new THREE.DirectionalLight(0xffffff, 2.4);
sun.position.set(0.5, 1, 0.2); camera.add(sun);
function poseDog(k) { // -> whether frame k shows the mesh (the refinement fitted it)
  if (!dog) return false;
  for (let j = 0; j < J; j++) { dog.bones[j].quaternion.fromArray(dog.rot, 4 * (k * J + j)); dog.bones[j].position.fromArray(dog.pos, 3 * (k * J + j)); }
  return dog.fitted[k] === 1; }
const show = {mesh: document.getElementById('show-mesh'), cloud: document.getElementById('show-cloud'), skeleton: document.getElementById('show-skeleton')};
if (!dog) { show.mesh.checked = false; show.mesh.disabled = true; }
if (!pts) { show.cloud.checked = false; show.cloud.disabled = true; }
document.getElementById('note').textContent = dog ? `mesh: the fitted dog (animation.glb, ${dog.nv} vertices)`
  : 'no mesh: PRED has no animation.glb (predicted with --refine none)';
document.body.dataset.mesh = dog ? 'on' : 'none';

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
  const fitted = poseDog(k);
  slider.value = String(k); num.textContent = `${k + 1}/${F}`;
  label.textContent = `frame ${D.frames[k]}, mean score ${(mean / Math.max(n, 1)).toFixed(2)}` + (pts ? `, ${pts.dog[k].length / 3} dog points` : ', no recording')
    + (dog && !fitted ? ', not fitted: no mesh' : '');
  document.body.dataset.frame = String(k); applyShown();
}
function applyShown() { bones.visible = jointPts.visible = show.skeleton.checked;
  dogCloud.visible = bgCloud.visible = show.cloud.checked;
  if (dog) dog.mesh.visible = show.mesh.checked && dog.fitted[cur] === 1; }
for (const c of Object.values(show)) c.addEventListener('change', applyShown);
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
function frameFromHash() { // '#frame=K': show frame index K, paused (the screenshot test's hook)
  const m = /(?:^#|&)frame=(\d+)/.exec(location.hash);
  if (m) { setPlaying(false); showFrame(Math.min(F - 1, parseInt(m[1]))); } }
window.addEventListener('hashchange', frameFromHash);
showFrame(0); frameFromHash();
function tick(now) { if (playing) { acc += now - last; const step = 1000 / D.fps; if (acc >= step) { acc %= step; showFrame((cur + 1) % F); } } last = now;
  renderer.render(scene, camera); requestAnimationFrame(tick); }
renderer.render(scene, camera);
if (!document.body.dataset.viewer) document.body.dataset.viewer = 'ready';   // scripts/check_viewer.sh looks for this
requestAnimationFrame(tick);
"""
