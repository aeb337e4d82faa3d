"""Refinement of a predicted sequence, as `rgbddog predict --refine` runs it: choose the dog (estimated
from the predicted bones, a preset, a params JSON or an earlier shape.json), fit the pose prior, optionally align the mesh to
the depth, and export the kinematic skeleton (BVH), the animated skinned dog (glTF) and the posed meshes
(OBJ per frame).

Camera frame: OpenCV axes (x right, y down, z forward), metres. The BVH is y-up (BVH's convention): it is
the camera frame turned 180 degrees about x (y up, z towards the camera), so a viewer shows the dog
upright as the camera saw it; the glTF is turned the same way. Given a rigid map camera -> world
(`cam_to_world`, (4, 4), e.g. the floor frame of `segment.ground.floor_frame`), both are written in
that world frame instead.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..body.dog import Dog
from ..body.skeleton import LEG_CHAINS
from ..body.params import dog_from_spec
from ..body.rotations import matrix_to_quat, quat_multiply
from ..body.shape_model import ShapeModel
from ..errors import InputError
from ..body.motion import Motion
from ..io.bvh import write_bvh
from ..files import atomic_write_text
from ..framestore import BLOCK, FrameStore, block_rows, release
from .config import FIT_MODES, FitConfig
from .fit import FitResult, PriorFitter, bad_frames
from .shape import estimate_dog

CAM_TO_Y_UP = np.diag([1.0, -1.0, -1.0, 1.0])    # camera -> y-up: 180 degrees about x, as a (4, 4) rigid map


def world_transform(cam_to_world: np.ndarray | None) -> np.ndarray:
    """The (4, 4) camera -> world map the BVH and glTF are written in: cam_to_world, or the y-up turn."""
    return CAM_TO_Y_UP if cam_to_world is None else np.asarray(cam_to_world)


#: fewest fully visible, usable frames the shape is estimated from; with fewer, a size-matched preset
MIN_SHAPE_FRAMES = 3


def choose_dog(shape: str, joints_cam: np.ndarray, shape_model_path,
               usable: np.ndarray | None = None) -> tuple[Dog, np.ndarray | None, str]:
    """'estimate' (bones of the predicted joints (F, 43, 3) -> shape model), a preset name, a params JSON
    or a predict shape.json (`body.params.dog_from_spec`) -> (dog, shape coefficients or None, a note: ""
    or why the estimate was not used). usable (F,) bool: the frames the estimate may use (fully
    visible, confident); NaN/collapsed frames never count. With fewer than MIN_SHAPE_FRAMES of them,
    the preset whose bones sum closest to the predicted bones' is used."""
    if shape != "estimate":
        return (*dog_from_spec(shape, shape_model_path), "")
    ok = ~bad_frames(joints_cam) & (True if usable is None else np.asarray(usable, bool))
    if ok.sum() >= MIN_SHAPE_FRAMES:
        model = ShapeModel.load(shape_model_path)
        return (*estimate_dog(model, joints_cam, ok), "")
    dog = size_matched_preset(joints_cam[~bad_frames(joints_cam)])
    return dog, None, (f"{int(ok.sum())} fully visible frames (fewer than {MIN_SHAPE_FRAMES}): the shape is the "
                       f"preset '{dog.name}', matched to the predicted size, not estimated")


#: each breed preset's 42 bone lengths summed (m; `make_dog(preset(name))`, anatomy 1), so that the size
#: match builds one dog, not twenty (~1 s each); tests/refine/test_sequence.py checks it against make_dog.
#: After a change to the generator: {n: round(make_dog(preset(n)).bone_lengths.sum(), 4) for n in PRESET_NAMES}
PRESET_BONE_TOTALS = {
    "chihuahua": 1.4631, "jack_russell": 1.9036, "dachshund": 1.7486, "corgi": 1.8818, "pug": 1.8103,
    "beagle": 2.5264, "basset_hound": 2.8082, "bulldog": 2.2538, "whippet": 3.3790, "greyhound": 5.0086,
    "border_collie": 3.4997, "labrador": 3.7819, "german_shepherd": 4.3283, "husky": 3.5460, "boxer": 3.5561,
    "dalmatian": 3.8545, "poodle": 3.5531, "rottweiler": 3.8589, "great_dane": 5.1898, "saint_bernard": 4.8690,
}


def size_matched_preset(joints_cam: np.ndarray) -> Dog:
    """The breed preset whose 42 bones sum closest to the median sum of the predicted joints' (F, 43, 3)
    (the beagle, mid-sized, without any frame)."""
    from ..body.dog import make_dog
    from ..body.params import preset
    from ..body.skeleton import bone_lengths
    if len(joints_cam) == 0:
        return make_dog(preset("beagle"))
    total = float(np.nanmedian(bone_lengths(joints_cam).sum(-1)))
    return make_dog(preset(min(PRESET_BONE_TOTALS, key=lambda n: abs(PRESET_BONE_TOTALS[n] - total))))


#: the fit runs in windows of WINDOW frames (the temporal term couples a window), each sharing OVERLAP
#: frames with the one before: memory bounded by a window, whatever the sequence's length
WINDOW, OVERLAP = 128, 8


def refine(joints_cam, uv, cam, dog: Dog, prior, mode: str, clouds=None, cfg: FitConfig = FitConfig(),
           progress=None, store: FrameStore | None = None) -> FitResult:
    """Predicted joints (F, 43, 3), pixels (F, 43, 2), cam (fx, fy, cx, cy) -> the prior fit (mode
    'prior') or the prior fit with mesh alignment (mode 'prior+mesh'; clouds: an iterator of (position,
    mesh_align.DepthCloud) in position order, read as the windows need them). Windows of WINDOW frames
    share OVERLAP frames, whose second fit is dropped: one `PriorFitter.fit` for F <= WINDOW. store: a
    `framestore.FrameStore` to hold the result's arrays on disk (a long sequence), else in memory."""
    if mode not in FIT_MODES:
        raise InputError(f"unknown refinement '{mode}' for a fit; choose from {', '.join(FIT_MODES)}")
    if mode == "prior+mesh" and clouds is None:
        raise InputError("--refine prior+mesh needs the depth frames")
    fitter = PriorFitter(prior, dog, cfg)
    clouds = iter(clouds) if mode == "prior+mesh" else None
    F = len(joints_cam)
    shapes = (("j", (43, 3)), ("q", (43, 4)), ("t", (43, 3)), ("l", ()))
    out = {k: np.full((F,) + s, np.nan) if store is None else store.empty(f"fit_{k}", (F,) + s, fill=np.nan)
           for k, s in shapes}
    flagged = np.zeros(F, bool)
    held, start = {}, 0                                            # held: position -> cloud of the window
    while start < F:
        lo = max(0, start - OVERLAP)
        hi = min(F, lo + WINDOW)
        window = None
        if clouds is not None:
            while len(held) < hi - lo:
                i, c = next(clouds)
                held[i] = c
            window = [held[i] for i in range(lo, hi)]
        res = fitter.fit(np.array(joints_cam[lo:hi]), np.array(uv[lo:hi]), cam, clouds=window)
        new = slice(start - lo, hi - lo)
        for key, arr in (("j", res.joints_cam), ("q", res.quats), ("t", res.translations), ("l", res.loss)):
            out[key][start:hi] = arr[new]
        release(joints_cam, uv, *out.values())
        flagged[start:hi] = res.flagged[new]
        held = {i: c for i, c in held.items() if i >= hi - OVERLAP}
        start = hi
        _trim_heap()
        if progress:
            progress(start, F)
    return FitResult(out["j"], out["q"], out["t"], out["l"], flagged)


def _trim_heap() -> None:
    """Hand the C heap's free pages back to the system (glibc's malloc_trim; elsewhere nothing): each
    window's clouds and tensors have their own sizes, and the freed blocks otherwise stay in the heap,
    fragmented, so that the resident memory creeps up window after window (docs/benchmarks.md)."""
    global _LIBC
    if _LIBC is None:
        try:
            import ctypes
            _LIBC = ctypes.CDLL("libc.so.6")
            _LIBC.malloc_trim.argtypes = [ctypes.c_size_t]
        except (OSError, AttributeError):
            _LIBC = False
    if _LIBC:
        _LIBC.malloc_trim(0)


_LIBC = None


#: The refinement guard. rel = a frame's fit loss (the weighted mean distance to the network's joints,
#: m) over the dog's size (the sum of its 42 bones, m). A frame with rel above GUARD_LIMIT, or above
#: GUARD_RATIO x the sequence's median and GUARD_LIMIT / 2, lost the network's joints: it keeps them.
#: Chosen on validation shards, not the test split (docs/benchmarks.md, "Refinement guard and blend").
GUARD_LIMIT, GUARD_RATIO = 0.10, 4.0
#: The blend: a joint where the fit and the network agree within about BLEND_TAU x the dog's size takes
#: the network's position (the network is the finer measurement there), where they disagree the fit's
#: (the network is the outlier): weight exp(-(distance / tau)^2) on the network.
BLEND_TAU = 0.025


def far_from_network(loss: np.ndarray, dog: Dog) -> np.ndarray:
    """(F,) fit losses (m, NaN = not fitted) -> (F,) bool: the fit stayed far from the network's joints."""
    rel = np.nan_to_num(np.asarray(loss, float), nan=0.0) / float(dog.bone_lengths.sum())
    fitted = np.isfinite(np.asarray(loss, float))
    if not fitted.any():
        return np.zeros(len(rel), bool)
    median = float(np.median(rel[fitted]))
    return fitted & ((rel > GUARD_LIMIT) | ((rel > GUARD_RATIO * median) & (rel > GUARD_LIMIT / 2)))


def exchanged_legs(fit_joints: np.ndarray, net_joints: np.ndarray) -> np.ndarray:
    """(F, 43, 3) fitted and network joints -> (F, len(LEG_CHAINS)) bool: the fit put the pair's left leg
    where the network has the right one and the other way round (each chain's mean joint distance to the
    network's other chain, summed over the two, is the smaller). NaN network joints: False."""
    out = np.zeros((len(fit_joints), len(LEG_CHAINS)), bool)
    for k, (left, right) in enumerate(LEG_CHAINS):
        d = lambda a, b: np.linalg.norm(fit_joints[:, a] - net_joints[:, b], axis=-1).mean(-1)
        out[:, k] = d(left, right) + d(right, left) < d(left, left) + d(right, right)
    return out


def blend_with_network(fit_joints: np.ndarray, net_joints: np.ndarray, dog: Dog, tau: float = BLEND_TAU) -> np.ndarray:
    """Fitted (F, 43, 3) and network (F, 43, 3) joints, camera m -> (F, 43, 3): per joint the network's
    where the two agree (within about tau x the dog's size), the fit's where they do not; and the
    network's for both legs of a pair the fit exchanged (`exchanged_legs`: the network's side check set
    which leg is which from the body; a prior fit that swaps them took the mirrored step: on a walking
    great dane, 4 of 45 frames, each +0.5 head units). tau 0: the fit."""
    if tau <= 0:
        return fit_joints
    dist = np.linalg.norm(net_joints - fit_joints, axis=-1)
    w = np.exp(-(dist / (tau * float(dog.bone_lengths.sum()))) ** 2)
    w = np.where(np.isfinite(w), w, 0.0)
    swapped = exchanged_legs(fit_joints, net_joints)
    for k, (left, right) in enumerate(LEG_CHAINS):
        w[:, left + right] = np.where(swapped[:, k, None] & np.isfinite(dist[:, left + right]), 1.0, w[:, left + right])
    return fit_joints + w[..., None] * (np.nan_to_num(net_joints) - fit_joints)


def combine_with_network(fit: FitResult, net_joints: np.ndarray, dog: Dog,
                         store: FrameStore | None = None) -> tuple[np.ndarray, np.ndarray, FitResult]:
    """What predict outputs from a fit and the network's joints (F, 43, 3) camera m -> (joints (F, 43, 3):
    the blend where fitted, the network's where the fit failed or the guard fired; far (F,) bool: the
    guard's frames; the fit with those frames flagged too, so the BVH, glTF and meshes skip them).
    store: where the joints go (block by block, on disk), else memory."""
    far = far_from_network(fit.loss, dog) & ~fit.flagged
    fit = replace(fit, flagged=fit.flagged | far)
    shape = np.shape(net_joints)
    joints = np.empty(shape) if store is None else store.empty("joints3d", shape)
    for s, (flagged, fit_j, net_j) in block_rows(fit.flagged, fit.joints_cam, net_joints):
        joints[s] = np.where(flagged[:, None, None], net_j, blend_with_network(fit_j, net_j, dog))
        release(joints)
    return joints, far, fit


def _filled_motion(dog: Dog, fit: FitResult, to_world: np.ndarray | None = None,
                   store: FrameStore | None = None):
    """(quats (F, 43, 4), root positions (F, 3), translations (F, 43, 3)) in the camera frame, flagged
    frames repeating the previous pose (the neutral stance before the first good frame); with to_world
    ((4, 4) rigid) the root's rotation and position mapped into that frame. Block by block, into
    `store` (on disk) when given."""
    F = len(fit.flagged)
    make = (lambda name, shape: np.empty(shape)) if store is None else store.empty
    q, t, root = make("filled_quats", (F, 43, 4)), make("filled_translations", (F, 43, 3)), np.empty((F, 3))
    last = (dog.neutral_quats, np.zeros(3), np.zeros((43, 3)))
    for s, (ok, fq, fj, ft) in block_rows(~fit.flagged, fit.quats, fit.joints_cam, fit.translations):
        bq, broot, bt = np.empty_like(fq), np.empty((len(ok), 3)), np.empty_like(ft)
        for f in range(len(ok)):
            last = (fq[f], fj[f, 0], ft[f]) if ok[f] else last
            bq[f], broot[f], bt[f] = last
        if to_world is not None:
            T = np.asarray(to_world)
            bq[:, 0] = quat_multiply(np.broadcast_to(matrix_to_quat(T[:3, :3]), bq[:, 0].shape), bq[:, 0])
            broot = broot @ T[:3, :3].T + T[:3, 3]
        q[s], root[s], t[s] = bq, broot, bt
        release(q, t)
    return q, root, t


def write_skeleton_bvh(path: Path, dog: Dog, fit: FitResult, frame_time: float,
                       cam_to_world: np.ndarray | None = None, store: FrameStore | None = None) -> None:
    """The fitted skeleton as BVH: y-up (the 180-degree turn, see the module doc), or in the world frame
    of cam_to_world ((4, 4) rigid, metres) when given; flagged frames repeat the previous pose. store:
    where the motion is made (a long sequence, on disk), else memory."""
    q, root, t = _filled_motion(dog, fit, world_transform(cam_to_world), store)
    write_bvh(path, Motion(dog.offsets, q, root, t, frame_time))


def write_animation_glb(path: Path, dog: Dog, fit: FitResult, frame_time: float,
                        cam_to_world: np.ndarray | None = None, store: FrameStore | None = None) -> None:
    """The fitted dog, skinned mesh and skeleton animated over the sequence, as binary glTF (io.gltf):
    under the 180-degree turn, or under cam_to_world ((4, 4) rigid, metres) when given."""
    from ..io.gltf import write_glb
    q, root, t = _filled_motion(dog, fit, store=store)
    write_glb(path, dog.vertices_common, dog.faces, dog.weights, dog.offsets, q, root, t, frame_time,
              to_world=cam_to_world)


def write_meshes(out_dir: Path, dog: Dog, fit: FitResult, frames: np.ndarray) -> int:
    """One OBJ per fitted frame (camera frame) -> the number written."""
    import gc
    from ..io.export import obj_text
    n = 0
    for k in np.flatnonzero(~fit.flagged):
        verts = dog.pose(np.array(fit.quats[k:k + 1]), np.array(fit.joints_cam[k:k + 1, 0]),
                         np.array(fit.translations[k:k + 1]))[0]
        atomic_write_text(out_dir / f"{int(frames[k]):06d}.obj", obj_text(verts, dog.faces))
        n += 1
        if n % MESH_GC_EVERY == 0:
            # trimesh's export leaves ~150 KB of reference cycles a mesh, which the cyclic collector
            # otherwise takes only now and then: memory would grow with the recording's length
            gc.collect()
        if n % BLOCK == 0:
            release(fit.quats, fit.joints_cam, fit.translations)
    gc.collect()
    return n


MESH_GC_EVERY = 64
