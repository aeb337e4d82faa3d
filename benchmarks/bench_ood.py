"""Out-of-distribution benchmark (issue 15 item 9): dogs, motions, renderer and sensor the network was not
trained on, scored against their true joints.

    .venv/bin/python benchmarks/bench_ood.py --meshes /work/shared/meshes/quaternius \\
        [--models A.safetensors B.safetensors] [--frames 24] [--refine none,fast,prior+mesh] \\
        [--views side,front,behind,above] [--sensors kinect_v2_tof,azure_nfov_tof] [--items ...] \\
        [--masks true|auto] [--supersample 2] [--out out/bench_ood] [--seed 0] [--keep-renders]

What is measured. Items:
- the 7 Quaternius rigged meshes (docs/external_meshes.md) with their own clips, one per pose family:
  Walk/Walking -> walking, Gallop/Run -> running, Idle -> standing, Eating -> head_low (the window of the
  clip where the head is lowest), Death -> lying_side (from the moment the body has settled on the floor,
  holding the clip's last pose once it ends), each scaled to a plausible withers height (`WITHERS`) by
  `external_rigs.body_frame_transform`. `IN_TRAINING` says which may be in a training set (UAAP_Fox and
  Pack2017_Cat never are); the shipped model was trained on none of them.
- our test split's presets (`TEST_PRESETS`, configs/test_cpu.json) doing our generated actions walk ->
  walking, trot -> running, sit -> sitting, lie_down -> lying, posed by `Dog.pose`: the renderer and the
  sensor differ from training, not the dog. Walk and trot are put on a treadmill: a straight line fitted
  to the root's horizontal path over the window is subtracted from every vertex and joint (the travel
  goes, the stride's surge and sway stay); the Quaternius clips are in place already.
Frames: `--frames` consecutive frames at 30 fps (the refinements' assumed rate, passed to predict as fps):
the clip's time k / 30 s (cyclic clips wrap); for our actions the last frames of a 60-fps motion of
max(2, 1.6 + frames / 30) s, every second frame (after the 1.5-s blend into sit / lie_down).
Scene: the dog on a floor (y = 0, or the lowest vertex of the window when it sinks below) and a wall 1 m
behind the dog's centre on the far side from the camera, 8 m wide and 3 m high. Camera (OpenCV axes) on a
sphere round the dog's mean shared-joint position, `camera.orbit_pose`: distance clamp(4.5 * withers,
1.5, 3.5) m; views side = azimuth 90 (the dog's left flank), front = 0 (its face), behind = 180 (its
rear), each at 15 degrees elevation, above = azimuth 90 at 70 degrees. Rendering: `eval.raycast` (Embree,
`--supersample` sub-rays per pixel side) and `eval.tof_noise` (presets kinect_v2_tof, azure_nfov_tof with
their own intrinsics), seeded per sequence and frame. Masks: the ray caster's dog label (`--masks true`),
or none (`--masks auto`: predict finds the dog in the depth). `--without-tail` (a diagnostic) renders the
external meshes without their tails' faces (`tail_faces`), the joints unchanged.
Prediction: `rgbddog.predict(depth (T, H, W) float32 m, the sensor's intrinsics, masks, model=..,
prior=.., refine=mode, fps=30, frame="camera")` with the default ("best") profile otherwise: soft decoder,
flip + 3 scales, side check. The network's output is the same in every mode (`Prediction.network_joints3d`),
so "none" is read from the first refining call rather than run again; each other mode is one predict
call, and as the API takes depth, not a network output, the network is wrapped (`memo_network`) so that
the later calls get the first call's maps back: the network runs once per sequence and model.

Columns (per model x item x family x view x sensor x refine; one row = one sequence):
- in training?: no (held out) / maybe (may be in a training set with external meshes) / no (test split)
- frames: frames predict used (of --frames; skipped ones, e.g. no mask, are left out of every metric)
- PA-MPJPE, PA-PCK3D: eval.metrics' definitions in head units (the TRUE head -> nose bone = 2 units, per
  frame; all three rigs share head and nose, a rig that did not would be refused), on the joints the rig
  shares (`external_rigs.shared_joints`; all 43 for our dogs) only: the Procrustes alignment (rotation,
  translation, scale, per frame) is fitted on those joints alone. PCK: within 1 unit.
- MPJPE root (hu, mm): no Procrustes, both skeletons translated to put their root joints on each other
  (camera frame): head units, and millimetres.
- paw r: paw-swing correlation (`eval.metrics.paw_swing_correlation`): per leg, each paw's (lHand, rHand,
  lFoot, rFoot) offset from the top of its own leg (lArm, rArm, lLeg, rLeg) along the TRUE skeleton's
  forward axis (hips -> shoulders) of each frame, true vs predicted, Pearson over the sequence; NaN for
  a still leg (true std < 1 cm); the column is the mean over the legs with a value (blank: none).
- static: the static baseline's PA-MPJPE: each frame's prediction (shared joints) moved onto the first
  frame's by a Procrustes similarity, their mean taken as one pose, and that pose scored on every frame.
  ratio = PA-MPJPE / static (< 1: the prediction follows the motion better than one fixed pose would).
- turned round: the share of frames whose predicted body faces more than 90 degrees away from the true
  one (`eval.metrics.turned_round`, hips -> shoulders, camera frame). PA-MPJPE's alignment turns such a
  skeleton back before scoring it; the root-aligned MPJPE does not.
Aggregates: means over sequences (each sequence weighs the same) by view and by family, per model and
refinement; paw r over walking and running sequences only (legs with a value).

Acceptance lines (issue 15), per model and refinement:
- side-view paw r (walking + running, side view) >= 0.85;
- side-view PA-MPJPE (all families) <= 1.3 x the in-distribution test-split figure (--in-dist-network for
  refine none, --in-dist-refined for the others; defaults 0.552 / 0.511, the model card's);
- side-view better than static by >= 40 %: mean PA-MPJPE / mean static <= 0.6 over the side-view walking
  and running sequences (standing still, one pose IS the answer, so those are left out; until session 18
  this line took every view);
- behind view: behind-view walking PA-MPJPE <= 1.3 x side-view walking; lying (lying and lying_side),
  sitting, head_low: the family's side-view PA-MPJPE <= 1.3 x side-view walking (one factor at a time).

Output: the tables (markdown) on stdout and in --out/results.md, every row in --out/results.json,
per-sequence results cached in --out/seqs/<model>/ (json + npz of true and predicted joints, each written
atomically when the sequence is done; a rerun skips done ones: kill and restart at will; with
--keep-renders also each sequence's render, in --out/renders/, so that a later call with another model
only predicts), and one contact
sheet per item in --out/sheets/<item>.png (rows = families, columns = views, the first sensor, the
middle frame: noisy depth, true shared joints thin white, the last refinement mode's joints in colour).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # the IK of generated actions (docs/benchmarks.md, issue 18)

import numpy as np  # noqa: E402

from rgbddog.camera import orbit_pose, project  # noqa: E402
from rgbddog.errors import InputError  # noqa: E402
from rgbddog.eval.metrics import head_scale, paw_swing_correlation, procrustes_align, turned_round  # noqa: E402
from rgbddog.body.skeleton import JOINT_INDEX  # noqa: E402
from rgbddog.files import atomic_savez, atomic_write, atomic_write_text  # noqa: E402

FPS = 30.0
DOG, FLOOR, WALL = 1, 2, 3                      # ray-cast labels
#: withers height (m) each Quaternius file is scaled to
WITHERS = {"Farm2018_Pug": 0.30, "UAAP_ShibaInu": 0.38, "UAAP_Fox": 0.40, "UAAP_Husky": 0.55, "UAAP_Wolf": 0.75,
           "Pack2017_Wolf": 0.75, "Pack2017_Cat": 0.25}
#: never in any training set: the held-out external meshes
HELD_OUT = ("UAAP_Fox", "Pack2017_Cat")
#: whether an external mesh may be in a training set (models trained with the external meshes, issue 15;
#: the shipped model was trained on procedural dogs only)
IN_TRAINING = {name: name not in HELD_OUT for name in WITHERS}
#: the presets of the test split (configs/test_cpu.json "dogs"; its other test dogs are random:1000, 1001)
TEST_PRESETS = ("jack_russell", "corgi", "border_collie", "rottweiler")
#: our generated action -> pose family
ACTION_FAMILY = {"walk": "walking", "trot": "running", "sit": "sitting", "lie_down": "lying"}
#: pose family -> the Quaternius clips that show it, first found wins (names after "AnimalArmature|")
CLIP_FAMILY = {"walking": ("Walk", "Walking"), "running": ("Gallop", "Run"), "standing": ("Idle",),
               "head_low": ("Eating", "Idle_2_HeadLow"), "lying_side": ("Death",)}
CYCLIC = ("walking", "running")
MOVING = ("walking", "running")
FAMILIES = ("walking", "running", "standing", "head_low", "sitting", "lying", "lying_side")
#: view -> (azimuth, elevation) degrees; azimuth 0 = in front of the dog, 90 = its left
VIEWS = {"side": (90.0, 15.0), "front": (0.0, 15.0), "behind": (180.0, 15.0), "above": (90.0, 70.0)}
WALL_BEHIND_M = 1.0
#: bumped when what a cached sequence holds changes
CACHE_VERSION = 2                # 2: rows have "turned"


# ---------------------------------------------------------------- sequences in our body frame

@dataclass
class Sequence:
    """One pose family of one item in our body frame (metres, x = the dog's left, y up, z forward):
    vertices (T, V, 3), faces (F, 3), joints (T, 43, 3) with NaN rows where the rig has no counterpart,
    shared (43,) bool, withers (m), clip (the clip or action it comes from)."""
    item: str
    family: str
    clip: str
    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray
    shared: np.ndarray
    withers: float


def external_families(asset) -> dict[str, str]:
    """family -> the asset's clip name for it (families without a clip left out)."""
    from rgbddog.io.glb_skinned import clip_names
    short = {n.split("|")[-1]: n for n in clip_names(asset)}
    return {fam: next(short[c] for c in names if c in short)
            for fam, names in CLIP_FAMILY.items() if any(c in short for c in names)}


def clip_times(family: str, duration: float, n: int, joints_at) -> np.ndarray:
    """(n,) clip times of the window for a family: k / FPS (wrapped for cyclic clips, held at the end
    otherwise); head_low: the window, on a 0.1-s grid, with the lowest mean head height; lying_side: from
    the moment the root is within 10 % of its total drop of its final height. joints_at(t) -> (43, 3)."""
    k = np.arange(n) / FPS
    if family in CYCLIC:
        return np.mod(k, duration)
    start = 0.0
    if family == "head_low":
        def head_height(s):            # mean over the window starting at s
            return np.mean([joints_at(min(s + g, duration))[JOINT_INDEX["head"], 1] for g in np.linspace(0, k[-1], 6)])
        start = float(min(np.arange(0.0, max(duration - k[-1], 0.0) + 1e-9, 0.1), key=head_height))
    elif family == "lying_side":
        ts = np.linspace(0.0, duration, 61)
        y = np.array([joints_at(t)[0, 1] for t in ts])
        moving = np.flatnonzero(np.abs(y - y[-1]) > 0.1 * abs(y[0] - y[-1]))
        start = float(ts[moving[-1] + 1]) if len(moving) else 0.0
    return np.minimum(start + k, duration)


def tail_faces(asset, rig: str) -> np.ndarray:
    """(F,) bool: the faces of the asset's tail (a vertex mostly skinned to `external_rigs.tail_bones`)."""
    from rgbddog.motion.external_rigs import mostly_on, tail_bones
    return mostly_on(asset, tail_bones(asset, rig))[asset.faces].any(1)


def external_sequence(path: Path, family: str, n: int, without_tail: bool = False) -> Sequence:
    """A Quaternius file's clip for `family`, n frames at FPS, in our body frame at its WITHERS height;
    without_tail: the tail's faces (`tail_faces`) left out of the mesh (a diagnostic: the joints stay)."""
    from rgbddog.io.glb_skinned import clip_duration, pose_nodes, read_glb, skin_vertices
    from rgbddog.motion.external_rigs import (body_frame_transform, detect_rig, external_joints, rig_points,
                                              shared_joints, transform_points)
    asset = read_glb(path)
    rig = detect_rig(asset)
    M = body_frame_transform(asset, rig, WITHERS[path.stem])
    rp = rig_points(asset, rig)
    clip = external_families(asset)[family]

    def joints_at(t):
        return transform_points(M, external_joints(asset, rig, pose_nodes(asset, clip, t), rp))
    times = clip_times(family, clip_duration(asset, clip), n, joints_at)
    worlds = [pose_nodes(asset, clip, float(t)) for t in times]
    verts = np.stack([transform_points(M, skin_vertices(asset, w)) for w in worlds])
    joints = np.stack([transform_points(M, external_joints(asset, rig, w, rp)) for w in worlds])
    faces = asset.faces[~tail_faces(asset, rig)] if without_tail else asset.faces
    return Sequence(path.stem, family, clip.split("|")[-1], verts, faces, joints, shared_joints(rig),
                    WITHERS[path.stem])


def remove_travel(points: np.ndarray, root: np.ndarray) -> np.ndarray:
    """(T, ..., 3) points minus the straight line fitted (least squares) to the root's (T, 3) horizontal
    path: a treadmill (the stride's surge and sway stay)."""
    t = np.arange(len(root), dtype=np.float64)
    A = np.stack([t, np.ones_like(t)], -1)
    coef, *_ = np.linalg.lstsq(A, root[:, [0, 2]], rcond=None)
    line = np.zeros((len(root), 3))
    line[:, [0, 2]] = A @ coef
    return points - line.reshape((len(root),) + (1,) * (points.ndim - 2) + (3,))


_DOGS: dict = {}


def procedural_sequence(name: str, family: str, n: int, seed: int) -> Sequence:
    """One of our presets doing the action of `family`: the last n frames at FPS of a 60-fps generated
    motion, walk and trot on a treadmill (`remove_travel`)."""
    from rgbddog.body.dog import make_dog
    from rgbddog.body.params import load_params
    from rgbddog.motion.generate import ActionSpec, generate
    if name not in _DOGS:
        _DOGS.clear()
        _DOGS[name] = make_dog(load_params(name))
    dog = _DOGS[name]
    action = next(a for a, f in ACTION_FAMILY.items() if f == family)
    motion, _ = generate(dog, ActionSpec(action, seconds=max(2.0, 1.6 + n / FPS), seed=seed, fps=2 * FPS))
    idx = np.arange(motion.num_frames - 1 - 2 * (n - 1), motion.num_frames, 2)
    verts = dog.pose(motion.quats[idx], motion.root_pos[idx], motion.translations[idx])
    joints = motion.joints()[idx]
    if family in MOVING:
        root = joints[:, 0].copy()
        verts, joints = remove_travel(verts, root), remove_travel(joints, root)
    return Sequence(name, family, action, verts, dog.faces, joints, np.ones(43, dtype=bool),
                    float(dog.params.withers_height))


# ---------------------------------------------------------------- scene, camera, sensor

def camera_pose(seq: Sequence, view: str):
    """(R, t) world -> camera for a view, and the target (3,): the dog's mean shared-joint position."""
    target = np.nanmean(seq.joints[:, seq.shared].reshape(-1, 3), axis=0)
    az, el = VIEWS[view]
    distance = float(np.clip(4.5 * seq.withers, 1.5, 3.5))
    R, t = orbit_pose(target, 0.0, az, el, distance)
    return R, t, target, distance


def scenery(seq: Sequence, target: np.ndarray, R: np.ndarray, t: np.ndarray) -> list:
    """World meshes of the floor (y = the lower of 0 and the window's lowest vertex, 12 m square) and a wall
    (8 x 3 m) WALL_BEHIND_M beyond the dog's centre, facing the camera: [(vertices, faces, label)]."""
    from rgbddog.eval.raycast import plane_mesh
    y0 = min(0.0, float(seq.vertices[..., 1].min()))
    floor = plane_mesh((target[0] - 6, y0, target[2] - 6), (12, 0, 0), (0, 0, 12), (12, 12))
    eye = -R.T @ t
    away = np.array([target[0] - eye[0], 0.0, target[2] - eye[2]])
    away = away / max(np.linalg.norm(away), 1e-9)
    across = np.array([away[2], 0.0, -away[0]])
    centre = np.array([target[0], y0, target[2]]) + WALL_BEHIND_M * away
    wall = plane_mesh(centre - 4 * across, 8 * across, (0, 3, 0), (8, 3))
    return [(*floor, FLOOR), (*wall, WALL)]


def render(seq: Sequence, R, t, target, sensor, supersample: int, seed: int):
    """-> (noisy depth (T, H, W) float32 m, dog masks (T, H, W) bool, true joints (T, 43, 3) camera frame)."""
    from rgbddog.eval.raycast import raycast_depth
    from rgbddog.eval.tof_noise import apply_tof_noise
    cam = sensor.camera
    static = [(v @ R.T + t, f, lab) for v, f, lab in scenery(seq, target, R, t)]
    depth = np.zeros((len(seq.vertices), cam.height, cam.width), np.float32)
    masks = np.zeros(depth.shape, bool)
    for k, verts in enumerate(seq.vertices):
        clean, label, cos, _ = raycast_depth([(verts @ R.T + t, seq.faces, DOG)] + static, cam, supersample)
        depth[k] = apply_tof_noise(clean, cos, label, cam, sensor, np.random.default_rng([seed, k]))
        masks[k] = label == DOG
    return depth, masks, seq.joints @ R.T + t


# ---------------------------------------------------------------- metrics

#: a row's figures (None each when predict found no usable frame)
METRIC_KEYS = ("PA-MPJPE", "PA-PCK3D", "MPJPE_root_hu", "MPJPE_root_mm", "paw_r", "paw_r_legs", "static_PA-MPJPE",
               "ratio")


def static_pose(pred: np.ndarray) -> np.ndarray:
    """(F, J, 3) predicted joints -> the static baseline (F, J, 3): every frame moved onto the first by a
    Procrustes similarity, their mean pose on every frame."""
    onto_first = procrustes_align(pred, np.repeat(pred[:1], len(pred), 0))
    return np.repeat(onto_first.mean(0, keepdims=True), len(pred), 0)


def sequence_metrics(pred: np.ndarray, gt: np.ndarray, shared: np.ndarray) -> dict:
    """Predicted and true (F, 43, 3) camera-frame joints (metres), the rig's shared joints -> the row's
    metrics (module docstring): head units from the true head bone; Procrustes on the shared joints."""
    if not (shared[JOINT_INDEX["head"]] and shared[JOINT_INDEX["nose"]] and shared[0]):
        raise SystemExit("a rig without head, nose or root: head units / root alignment undefined")
    s = head_scale(gt)[:, None, None]
    p, g = pred[:, shared] * s, gt[:, shared] * s                  # the root is the first shared joint
    pa = np.linalg.norm(procrustes_align(p, g) - g, axis=-1)
    root = np.linalg.norm((p - p[:, :1]) - (g - g[:, :1]), axis=-1)
    static = static_pose(pred[:, shared]) * s
    static_pa = np.linalg.norm(procrustes_align(static, g) - g, axis=-1)
    legs = paw_swing_correlation(pred, gt)
    return {"PA-MPJPE": float(pa.mean()), "PA-PCK3D": float((pa <= 1.0).mean()),
            "MPJPE_root_hu": float(root.mean()), "MPJPE_root_mm": float(1000 * (root / s[..., 0]).mean()),
            "paw_r": float(np.nanmean(legs)) if np.isfinite(legs).any() else None,
            "paw_r_legs": [None if np.isnan(v) else float(v) for v in legs],
            "static_PA-MPJPE": float(static_pa.mean()), "ratio": float(pa.mean() / max(static_pa.mean(), 1e-12)),
            "turned": float(turned_round(pred, gt).mean())}


# ---------------------------------------------------------------- one sequence, cached

def memo_network(net):
    """The network with its outputs remembered by input (a torch module predict takes as `model`): the
    second predict call on the same frames (another refinement) gets the first call's maps back instead
    of running the network again. Exact (the same input bytes give the same maps); keeps only the last
    stack's maps, all predict reads. `forget()` between sequences."""
    import hashlib

    import torch

    class MemoNetwork(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.net, self.cfg, self.memo = net, net.cfg, {}

        def forward(self, x):
            data = x.detach().cpu().contiguous().numpy().tobytes()
            key = (tuple(x.shape), str(x.dtype), hashlib.blake2b(data, digest_size=16).digest())
            if key not in self.memo:
                self.memo[key] = self.net(x)[-1:]
            return self.memo[key]

        def forget(self):
            self.memo.clear()
    return MemoNetwork()


def predict_modes(depth, masks, cam, net, prior, modes):
    """-> {mode: (frames used, joints3d, joints2d, scores)}: one predict call per refining mode, the network
    run once (`memo_network`); "none" is the first call's network output (refine none alone if no mode
    refines)."""
    from rgbddog import predict
    out, first = {}, None
    net.forget()
    for mode in [m for m in modes if m != "none"] or ["none"]:
        p = predict(depth, cam, masks, model=net, prior=prior, refine=mode, fps=FPS, frame="camera")
        out[mode] = (p.frames, p.joints3d, p.joints2d, p.scores)
        first = first or p
    net.forget()
    if "none" in modes:
        out["none"] = (first.frames, first.network_joints3d, first.network_joints2d, first.scores)
    return {m: out[m] for m in modes}


def unit_name(item, family, view, sensor) -> str:
    return f"{item}__{family}__{view}__{sensor}"


def cache_paths(out: Path, model: str, unit: str) -> tuple[Path, Path]:
    base = out / "seqs" / model / unit
    return base.with_suffix(".json"), base.with_suffix(".npz")


def cached(out: Path, model: str, unit: str, settings: dict, modes) -> list | None:
    """The cached rows of a sequence when it was run with the same settings and every mode asked for."""
    path, _ = cache_paths(out, model, unit)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if doc.get("settings") != settings or not set(modes) <= {r["refine"] for r in doc["rows"]}:
        return None
    return [r for r in doc["rows"] if r["refine"] in modes]


def add_cache_args(ap: argparse.ArgumentParser) -> None:
    """The options of a script that reads this benchmark's cache (bench_ood_offsets.py, bench_ood_legs.py)."""
    ap.add_argument("--out", required=True, help="bench_ood.py's --out folder (its seqs/ cache is read)")
    ap.add_argument("--views", default="side", help="comma-separated views (side, front, behind, above)")
    ap.add_argument("--families", nargs="+", default=["walking", "running"])


def cached_sequences(out: Path, views: str, families):
    """Every cached sequence of --out (all models) seen from one of the comma-separated views in one of the
    families -> yields (unit name, its rows, its arrays: gt and pred_<refine>, (F, 43, 3) camera m)."""
    wanted = set(views.split(","))
    for meta in sorted(Path(out, "seqs").glob("*/*.json")):
        rows = json.loads(meta.read_text())["rows"]
        if rows[0]["view"] in wanted and rows[0]["family"] in families:
            yield meta.stem, rows, np.load(meta.with_suffix(".npz"))


def rendered(seq: Sequence, R, t, target, sensor, args, settings, unit: str, seed: int):
    """`render`'s (depth, masks, gt), read from --out/renders/<unit>.npz when --keep-renders kept one with
    the same settings (the render is the slow part on a CPU: a later call with another model skips it)."""
    path = args.out / "renders" / f"{unit}.npz"
    key = json.dumps({k: v for k, v in settings.items() if k != "masks"}, sort_keys=True)
    if args.keep_renders and path.exists():
        with np.load(path) as z:
            if str(z["settings"]) == key:
                return z["depth"], z["masks"], z["gt"]
    depth, masks, gt = render(seq, R, t, target, sensor, args.supersample, seed)
    if args.keep_renders:
        atomic_write(path, lambda f: np.savez(f, depth=depth, masks=masks, gt=gt, settings=np.array(key)))
    return depth, masks, gt


def run_unit(seq: Sequence, view: str, sensor, models: dict, prior, modes, args, settings, sheet: bool) -> None:
    """Render one sequence once, predict with every model and mode, write each model's cache files."""
    unit = unit_name(seq.item, seq.family, view, sensor.name)
    R, t, target, distance = camera_pose(seq, view)
    seed = zlib.crc32(f"{args.seed}/{unit}".encode())
    t0 = time.perf_counter()
    depth, masks, gt = rendered(seq, R, t, target, sensor, args, settings, unit, seed)
    t_render = time.perf_counter() - t0
    for name, net in models.items():
        if cached(args.out, name, unit, settings, modes) is not None:
            continue
        t1 = time.perf_counter()
        try:
            preds = predict_modes(depth, None if args.masks == "auto" else masks, sensor.camera, net, prior, modes)
        except InputError as e:                   # no usable frame at all: a row without figures, kept
            print(f"  {name} {unit}: {e}", flush=True)
            preds = {mode: (np.zeros(0, int), None, None, None) for mode in modes}
        t_pred = time.perf_counter() - t1
        rows, arrays = [], {"gt": gt}
        for mode, (frames, j3, j2, scores) in preds.items():
            m = sequence_metrics(j3, gt[frames], seq.shared) if len(frames) else dict.fromkeys(METRIC_KEYS)
            rows.append({"model": name, "item": seq.item, "kind": kind(seq.item), "in_training": training_label(seq.item),
                         "family": seq.family, "clip": seq.clip, "view": view, "sensor": sensor.name, "refine": mode,
                         "frames": int(len(frames)), "of": int(len(gt)), "shared": int(seq.shared.sum()),
                         "withers_m": seq.withers, "camera_m": distance,
                         "head_over_withers": float(np.mean(2.0 / head_scale(gt)) / seq.withers), **m})
            if len(frames):
                arrays[f"frames_{mode}"], arrays[f"pred_{mode}"] = frames, j3
        for r in rows:
            r["seconds_render"], r["seconds_predict"] = round(t_render, 2), round(t_pred, 2)
        json_path, npz_path = cache_paths(args.out, name, unit)
        atomic_savez(npz_path, **arrays)
        atomic_write_text(json_path, json.dumps({"settings": settings, "rows": rows}, indent=1) + "\n")
        if sheet and name == next(iter(models)) and len(preds[modes[-1]][0]):
            frames, _, j2, scores = preds[modes[-1]]
            save_panel(args.out, seq, view, sensor, depth, frames, j2, scores, gt)
        best = rows[-1]
        print(f"  {name} {unit}: render {t_render:.1f} s, predict {t_pred:.1f} s; {best['refine']}: PA-MPJPE "
              f"{fmt(best['PA-MPJPE'])}, paw r {fmt(best['paw_r'])}, ratio {fmt(best['ratio'], 2)}", flush=True)


def kind(item: str) -> str:
    return "external" if item in WITHERS else "procedural"


def training_label(item: str) -> str:
    if item not in WITHERS:
        return "no (test split)"
    return "maybe" if IN_TRAINING[item] else "no (held out)"


# ---------------------------------------------------------------- contact sheets

def save_panel(out: Path, seq: Sequence, view: str, sensor, depth, frames, uv, scores, gt) -> None:
    """The sequence's middle used frame drawn by viz.overlay: noisy depth, the true shared joints thin
    white, the prediction in colour -> out/sheets/panels/<item>__<family>__<view>.png."""
    from rgbddog.viz.overlay import overlay_panel
    if len(frames) == 0:
        return
    k = len(frames) // 2
    fr = int(frames[k])
    uv_gt = project(gt[fr], sensor.camera)
    img = overlay_panel(depth[fr], uv[k], scores[k], frame=fr, text=f"{seq.family} {view} {sensor.name}", uv_gt=uv_gt)
    atomic_write(out / "sheets" / "panels" / f"{seq.item}__{seq.family}__{view}.png",
                 lambda fh: img.save(fh, format="PNG"))


def write_sheets(out: Path, items, views) -> list[Path]:
    """One contact sheet per item from its panels: rows = families, columns = views."""
    from PIL import Image
    from rgbddog.viz.overlay import contact_sheet
    written = []
    for item in items:
        imgs, labels = [], []
        for fam in FAMILIES:
            for view in views:
                p = out / "sheets" / "panels" / f"{item}__{fam}__{view}.png"
                if p.is_file():
                    imgs.append(Image.open(p).convert("RGB"))
                    labels.append(f"{fam} / {view}")
        if imgs:
            sheet = contact_sheet(imgs, columns=len(views), thumb_width=480, labels=labels)
            path = out / "sheets" / f"{item}.png"
            atomic_write(path, lambda fh: sheet.save(fh, format="PNG"))
            written.append(path)
    return written


# ---------------------------------------------------------------- tables and acceptance

def fmt(v, digits=3) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def mean(rows, key):
    vals = [r[key] for r in rows if r[key] is not None]
    return float(np.mean(vals)) if vals else None


def paw_mean(rows):
    """Mean paw-swing correlation over the legs with a value of the walking and running sequences."""
    vals = [v for r in rows if r["family"] in MOVING for v in (r["paw_r_legs"] or []) if v is not None]
    return float(np.mean(vals)) if vals else None


def row_table(rows) -> str:
    head = ("| model | item | in training? | family | view | sensor | refine | frames | PA-MPJPE | PA-PCK3D "
            "| MPJPE root (hu) | MPJPE root (mm) | paw r | static | ratio |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(f"| {r['model']} | {r['item']} | {r['in_training']} | {r['family']} | {r['view']} | {r['sensor']} "
                     f"| {r['refine']} | {r['frames']}/{r['of']} | {fmt(r['PA-MPJPE'])} | {fmt(r['PA-PCK3D'])} "
                     f"| {fmt(r['MPJPE_root_hu'])} | {fmt(r['MPJPE_root_mm'], 1)} | {fmt(r['paw_r'], 2)} "
                     f"| {fmt(r['static_PA-MPJPE'])} | {fmt(r['ratio'], 2)} |")
    return "\n".join(lines)


def group_table(rows, key: str, order) -> str:
    """Means by `key` (view, family or item) per model and refinement."""
    head = (f"| model | refine | {key} | sequences | PA-MPJPE | PA-PCK3D | MPJPE root (hu) | MPJPE root (mm) "
            "| paw r (walk/run) | static | PA / static | turned round |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for (model, mode), part in grouped(rows, ("model", "refine")).items():
        by = grouped(part, (key,))
        for (value,) in sorted(by, key=lambda k: order.index(k[0]) if k[0] in order else len(order)):
            g = by[(value,)]
            st = mean(g, "static_PA-MPJPE")
            label = f"{value} ({g[0]['in_training']})" if key == "item" else value
            lines.append(f"| {model} | {mode} | {label} | {len(g)} | {fmt(mean(g, 'PA-MPJPE'))} | {fmt(mean(g, 'PA-PCK3D'))} "
                         f"| {fmt(mean(g, 'MPJPE_root_hu'))} | {fmt(mean(g, 'MPJPE_root_mm'), 1)} | {fmt(paw_mean(g), 2)} "
                         f"| {fmt(st)} | {fmt(mean(g, 'PA-MPJPE') / st if st else None, 2)} | {fmt(mean(g, 'turned'), 2)} |")
    return "\n".join(lines)


def grouped(rows, keys) -> dict:
    out: dict = {}
    for r in rows:
        out.setdefault(tuple(r[k] for k in keys), []).append(r)
    return out


def check(label: str, value, target: float, below: bool = True) -> str:
    if value is None:
        return f"- {label}: no sequences -- not measured"
    ok = value <= target if below else value >= target
    return f"- {label}: {value:.3f} ({'<=' if below else '>='} {target:.3f}): {'PASS' if ok else 'FAIL'}"


def acceptance(rows, in_net: float, in_ref: float) -> str:
    lines = []
    for (model, mode), g in grouped(rows, ("model", "refine")).items():
        side = [r for r in g if r["view"] == "side"]
        side_walk = mean([r for r in side if r["family"] == "walking"], "PA-MPJPE")
        moving = [r for r in side if r["family"] in MOVING]        # the issue's line is about side views
        st = mean(moving, "static_PA-MPJPE")
        ref = in_net if mode == "none" else in_ref
        lines.append(f"**{model}, refine {mode}**")
        lines.append(check("side views, paw-swing r (walking + running)", paw_mean(side), 0.85, below=False))
        lines.append(check(f"side views, PA-MPJPE vs 1.3 x in-distribution {ref:.3f}", mean(side, "PA-MPJPE"), 1.3 * ref))
        lines.append(check("side views, walking + running, PA-MPJPE / static (better by >= 40 %)",
                           mean(moving, "PA-MPJPE") / st if st else None, 0.6))
        if side_walk is not None:
            behind = mean([r for r in g if r["view"] == "behind" and r["family"] == "walking"], "PA-MPJPE")
            lines.append(check(f"behind view (walking) vs 1.3 x side-view walking {side_walk:.3f}", behind, 1.3 * side_walk))
            for fam, label in ((("lying", "lying_side"), "lying"), (("sitting",), "sitting"), (("head_low",), "head_low")):
                v = mean([r for r in side if r["family"] in fam], "PA-MPJPE")
                lines.append(check(f"{label} (side view) vs 1.3 x side-view walking {side_walk:.3f}", v, 1.3 * side_walk))
        else:
            lines.append("- behind view and families vs side-view walking: no side-view walking sequence -- not measured")
    return "\n".join(lines)


def item_table(rows) -> str:
    """One line per item: what it is and the sizes that convert head units (hu) to metres."""
    head = "| item | kind | in training? | shared joints | withers (m) | camera (m) | head bone / withers |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for (item,), g in grouped(rows, ("item",)).items():
        r = g[0]
        lines.append(f"| {item} | {r['kind']} | {r['in_training']} | {r['shared']} | {r['withers_m']:.2f} "
                     f"| {r['camera_m']:.2f} | {mean(g, 'head_over_withers'):.3f} |")
    return "\n".join(lines)


def report(rows, views, in_net, in_ref) -> str:
    items = list(dict.fromkeys(r["item"] for r in rows))
    parts = ["## Items", item_table(rows), "## Per sequence", row_table(rows),
             "## By view", group_table(rows, "view", list(views)),
             "## By family", group_table(rows, "family", list(FAMILIES)),
             "## By item", group_table(rows, "item", items),
             "## Acceptance (issue 15)", acceptance(rows, in_net, in_ref)]
    return "\n\n".join(parts) + "\n"


# ---------------------------------------------------------------- main

def plan(args) -> list[tuple[str, str]]:
    """(item, family) pairs to run, in order: the Quaternius files, then our test presets."""
    from rgbddog.io.glb_skinned import read_glb
    pairs = []
    for path in sorted(Path(args.meshes).glob("*.glb")):
        if path.stem in WITHERS and (not args.items or path.stem in args.items):
            pairs += [(path.stem, fam) for fam in external_families(read_glb(path))]
    for name in TEST_PRESETS:
        if not args.items or name in args.items:
            pairs += [(name, fam) for fam in ACTION_FAMILY.values()]
    return [p for p in pairs if not args.families or p[1] in args.families]


def parse_args(argv=None):
    from rgbddog.eval.tof_noise import TOF_SENSORS
    from rgbddog.refine.config import REFINE_MODES
    from rgbddog.shipped import network_path
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", required=True, help="folder of the Quaternius .glb files")
    ap.add_argument("--models", nargs="+", default=[str(network_path())])
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--refine", default="none,fast,prior+mesh")
    ap.add_argument("--views", default=",".join(VIEWS))
    ap.add_argument("--sensors", default=",".join(TOF_SENSORS))
    ap.add_argument("--items", nargs="*", default=[], help="item names (glb stems, presets); default all")
    ap.add_argument("--families", nargs="*", default=[], help=f"pose families ({', '.join(FAMILIES)}); default all")
    ap.add_argument("--masks", choices=("true", "auto"), default="true")
    ap.add_argument("--supersample", type=int, default=2, help="ray-cast sub-rays per pixel side")
    ap.add_argument("--out", type=Path, default=Path("out/bench_ood"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--without-tail", action="store_true",
                    help="diagnostic: the external meshes rendered without their tails (use another --out)")
    ap.add_argument("--keep-renders", action="store_true",
                    help="keep each sequence's render in --out/renders/ (~20 MB each) and reuse it in later calls "
                         "with the same settings (delete the folder after changing the renderer or the scene)")
    ap.add_argument("--in-dist-network", type=float, default=0.552)
    ap.add_argument("--in-dist-refined", type=float, default=0.511)
    args = ap.parse_args(argv)
    args.refine, args.views, args.sensors = (s.split(",") for s in (args.refine, args.views, args.sensors))
    for values, known, what in ((args.refine, REFINE_MODES, "--refine"), (args.views, VIEWS, "--views"),
                                (args.sensors, TOF_SENSORS, "--sensors")):
        bad = [v for v in values if v not in known]
        if bad:
            ap.error(f"{what}: unknown {bad}; choose from {', '.join(known)}")
    if len({Path(m).stem for m in args.models}) != len(args.models):
        ap.error("--models: give files with different names (the name labels the rows and the cache folder)")
    if not 4 <= args.frames <= 300:
        ap.error("--frames must be 4..300")
    return args


def main(argv=None) -> None:
    from rgbddog.eval.tof_noise import TOF_SENSORS
    from rgbddog.net.model import load_model
    from rgbddog.prior.pose_prior import load_prior
    from rgbddog.shipped import prior_path
    args = parse_args(argv)
    models = {Path(m).stem: memo_network(load_model(m)) for m in args.models}
    prior = load_prior(prior_path())
    settings = {"version": CACHE_VERSION, "frames": args.frames, "seed": args.seed, "masks": args.masks,
                "supersample": args.supersample} | ({"without_tail": True} if args.without_tail else {})
    pairs = plan(args)
    total = len(pairs) * len(args.views) * len(args.sensors)
    print(f"{len(pairs)} (item, family) pairs x {len(args.views)} views x {len(args.sensors)} sensors = {total} "
          f"sequences of {args.frames} frames; models {', '.join(models)}; refine {', '.join(args.refine)}", flush=True)
    t_start, done = time.perf_counter(), 0
    for item, family in pairs:
        todo = [(v, s) for v in args.views for s in args.sensors
                if any(cached(args.out, m, unit_name(item, family, v, s), settings, args.refine) is None for m in models)]
        done += len(args.views) * len(args.sensors) - len(todo)
        if not todo:
            continue
        t0 = time.perf_counter()
        seq = (external_sequence(Path(args.meshes) / f"{item}.glb", family, args.frames, args.without_tail) if item in WITHERS
               else procedural_sequence(item, family, args.frames, args.seed))
        print(f"{item} {family} ({seq.clip}): {args.frames} frames posed in {time.perf_counter() - t0:.1f} s", flush=True)
        for view, sensor in todo:
            t1 = time.perf_counter()
            run_unit(seq, view, TOF_SENSORS[sensor], models, prior, args.refine, args, settings,
                     sheet=sensor == args.sensors[0])
            done += 1
            print(f"[{done}/{total}] {unit_name(item, family, view, sensor)} {time.perf_counter() - t1:.1f} s "
                  f"(elapsed {(time.perf_counter() - t_start) / 60:.1f} min)", flush=True)
    rows = [r for item, family in pairs for v in args.views for s in args.sensors for m in models
            for r in (cached(args.out, m, unit_name(item, family, v, s), settings, args.refine) or [])]
    text = report(rows, args.views, args.in_dist_network, args.in_dist_refined)
    print(text)
    atomic_write_text(args.out / "results.md", text)
    atomic_write_text(args.out / "results.json", json.dumps({"settings": settings, "models": args.models,
                                                             "rows": rows}, indent=1) + "\n")
    sheets = write_sheets(args.out, list(dict.fromkeys(i for i, _ in pairs)), args.views)
    print(f"{len(rows)} rows -> {args.out / 'results.json'}; {len(sheets)} contact sheets in {args.out / 'sheets'}; "
          f"{(time.perf_counter() - t_start) / 60:.1f} min")


if __name__ == "__main__":
    sys.exit(main())
