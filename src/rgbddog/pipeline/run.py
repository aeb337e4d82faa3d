"""`predict`: depth frames -> 3D joints, refined pose and shape (paper Figs. 2-3, stages 4-5), and
`Prediction.save`, which writes what `rgbddog predict` writes.

Frames: OpenCV camera axes (x right, y down, z forward), metres; pixels (u, v) with (0, 0) the centre
of the top-left pixel. Depth: uint16 millimetres (as in depth PNGs) or float metres, 0 = no reading.

The order: read the frames once (a recording path) -> find the dog (given masks win, else
`segment.dog_mask`) -> the network (`net.infer.predict_frames`) -> optionally the refinement
(`refine.sequence`: shape, prior fit, mesh alignment) -> a `Prediction`. Frames that cannot be used
are skipped with their reason; frames the refinement cannot fit keep the network's joints and are
flagged.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..body.dog import Dog
from ..camera import Intrinsics, load_camera, project
from ..errors import InputError
from ..files import atomic_write, atomic_write_text, output_folder
from ..io.joints_csv import write_joints2d, write_joints3d
from ..io.recording import DepthMetres, depth_metres, read_recording
from ..refine.fit import FitResult
from ..segment import dog_mask
from ..shipped import network_path, prior_path, shape_model_path
from .config import PredictConfig, resolve_fps


@dataclass(frozen=True)
class Prediction:
    """One predicted sequence. F = the frames that were used (frame numbers in `frames`).

    joints3d (F, 43, 3) m camera frame: refined where fitted, else the network's; joints2d (F, 43, 2)
    their pixels; scores (F, 43) the network's map peaks (about 1 = confident); flagged (F,) frames the
    refinement could not fit (their joints are the network's), with flag_reasons (F,) ("" if none);
    network_joints3d / network_joints2d the network alone; mask_area (F,) dog pixels; skipped
    ((frame, reason), ...) frames not used at all. With a refinement: dog (the fitted shape, a
    body.Dog), shape_coefficients (PCA, None for a given dog) and fit (per-frame pose: local rotations
    quats (F, 43, 4) with the root's body -> camera, translations (F, 43, 3), loss (F,)). config.fps is
    the resolved frame rate (never None): what skeleton.bvh, animation.glb and the video use.
    world: the frame skeleton.bvh and animation.glb are written in ("floor", "camera", or "camera (no
    floor found ...)" when config.frame is floor but the depth shows none); cam_to_world: (4, 4) the
    rigid map camera -> that frame (metres), None for the camera frame (the 180-degree turn about x);
    floor: the fitted floor (n (3,), d), n.p + d = 0 in the camera frame, or None."""
    frames: np.ndarray
    joints3d: np.ndarray
    joints2d: np.ndarray
    scores: np.ndarray
    flagged: np.ndarray
    flag_reasons: tuple
    network_joints3d: np.ndarray
    network_joints2d: np.ndarray
    mask_area: np.ndarray
    skipped: tuple
    cam: Intrinsics
    config: PredictConfig
    dog: Dog | None = None
    shape_coefficients: np.ndarray | None = None
    fit: FitResult | None = None
    depth: np.ndarray | None = field(default=None, repr=False, compare=False)   # (F, H, W) as given, for overlays
    world: str = "camera"
    cam_to_world: np.ndarray | None = field(default=None, compare=False)
    floor: tuple | None = field(default=None, compare=False)

    @property
    def refined(self) -> bool:
        return self.fit is not None

    def save(self, out_dir, meshes: bool = True, overlays: bool = True, video: str | None = None,
             overwrite: bool = False) -> list[str]:
        """Write what `rgbddog predict` writes (`write`) as one transaction (`files.output_folder`): the
        folder appears whole, with rgbddog.json (what ran) last, or not at all. A non-empty `out_dir` is
        refused unless `overwrite`, which replaces an earlier rgbddog output whole. Returns the names."""
        with output_folder(out_dir, overwrite, self.provenance(), OUTPUT_NAMES) as tmp:
            return self.write(tmp, meshes, overlays, video)

    def provenance(self) -> dict:
        """What rgbddog.json records: the version, the options, the frames used and skipped, the frame."""
        from dataclasses import asdict
        from .. import __version__
        return {"written_by": f"rgbddog {__version__} predict", "config": asdict(self.config),
                "frames": len(self.frames), "skipped": len(self.skipped), "flagged": int(self.flagged.sum()),
                "refined": self.refined, "world": self.world}

    def write(self, out_dir, meshes: bool = True, overlays: bool = True, video: str | None = None) -> list[str]:
        """Write joints3d.csv, joints2d.csv, overlays/NNNNNN.png, an optional video (.gif or .mp4, relative
        to out_dir) and skipped.csv; with a refinement also joints3d_network.csv, skeleton.bvh and
        animation.glb (y-up, in the frame `world`), frame.json (that frame), meshes/NNNNNN.obj and
        shape.json, into an existing or new folder as it is (each file atomic; `save` is the transaction).
        Returns the names written."""
        from ..viz.overlay import check_video_path
        if video:
            check_video_path(video)
        out = Path(out_dir)
        refined = _save_refinement(self, out, meshes) if self.refined else []
        extra = {"fit_loss": self.fit.loss, "flagged": self.flagged.astype(int)} if self.refined else None
        write_joints3d(out / "joints3d.csv", self.frames, self.joints3d, self.scores, extra)
        write_joints2d(out / "joints2d.csv", self.frames, self.joints2d, self.scores, self.mask_area)
        if overlays or video:
            _save_overlays(self, out, overlays, video)
        if self.skipped:
            atomic_write_text(out / "skipped.csv", "frame,reason\n" + "".join(
                f"{fr},\"{r.replace(chr(34), chr(39))}\"\n" for fr, r in self.skipped))
        return (["joints3d.csv", "joints2d.csv"] + (["overlays/", "contact_sheet.png"] if overlays else [])
                + ([video] if video else [])
                + refined + (["skipped.csv"] if self.skipped else []))


#: What `write` can put in a folder (and earlier versions did, before rgbddog.json): `save` with overwrite
#: replaces a folder holding only these (plus evaluate's metrics.json); a video's name is the user's.
OUTPUT_NAMES = ("joints3d.csv", "joints2d.csv", "overlays", "contact_sheet.png", "skipped.csv", "joints3d_network.csv",
                "skeleton.bvh", "animation.glb", "frame.json", "meshes", "shape.json", "metrics.json",
                "overlay.gif", "overlay.mp4")


def _save_refinement(pred: Prediction, out: Path, meshes: bool) -> list[str]:
    from ..refine.sequence import write_animation_glb, write_meshes, write_skeleton_bvh
    frame_time = 1.0 / pred.config.fps
    write_joints3d(out / "joints3d_network.csv", pred.frames, pred.network_joints3d, pred.scores)
    write_skeleton_bvh(out / "skeleton.bvh", pred.dog, pred.fit, frame_time, pred.cam_to_world)
    write_animation_glb(out / "animation.glb", pred.dog, pred.fit, frame_time, pred.cam_to_world)
    _save_frame(pred, out)
    n_mesh = write_meshes(out / "meshes", pred.dog, pred.fit, pred.frames) if meshes else 0
    coeffs = pred.shape_coefficients
    atomic_write_text(out / "shape.json", json.dumps({
        "shape": pred.config.shape, "coefficients": None if coeffs is None else [float(c) for c in coeffs],
        "bone_lengths_m": [float(b) for b in pred.dog.bone_lengths]}, indent=1) + "\n")
    return ["joints3d_network.csv", "skeleton.bvh", "animation.glb", "frame.json", "shape.json"] + (
        [f"meshes/ ({n_mesh} OBJ)"] if meshes else [])


def _save_frame(pred: Prediction, out: Path) -> None:
    """frame.json: the frame of skeleton.bvh and animation.glb, its (4, 4) camera -> world map and the floor."""
    from ..refine.sequence import world_transform
    T = world_transform(pred.cam_to_world)
    floor = None if pred.floor is None else {"normal": [float(v) for v in pred.floor[0]], "d_m": float(pred.floor[1])}
    atomic_write_text(out / "frame.json", json.dumps({
        "frame": pred.world, "cam_to_world": np.asarray(T).tolist(), "floor_plane_camera": floor}, indent=1) + "\n")


def _world(cfg: PredictConfig, cam: Intrinsics, depth, masks, roots: np.ndarray) -> dict:
    """The frame of the BVH and glTF: depth (F, H, W) as given, masks F (H, W) dog masks, roots (F, 3) the
    dog's root per frame (camera, m) -> Prediction's world, cam_to_world and floor."""
    if cfg.frame == "camera":
        return {}
    from ..segment.ground import floor_frame, floor_plane
    plane = floor_plane(DepthMetres(depth), masks, cam)
    ok = np.isfinite(roots).all(1)
    if plane is None or not ok.any():
        return {"world": "camera (no floor found in the depth; the camera frame turned 180 degrees about x)"}
    root = roots[ok].mean(0)
    if root @ plane[0] + plane[1] <= 0:
        return {"world": "camera (the fitted plane is not under the dog; the camera frame turned 180 degrees about x)"}
    return {"world": "floor", "cam_to_world": floor_frame(*plane, root), "floor": plane}


def _save_overlays(pred: Prediction, out: Path, overlays: bool, video: str | None) -> None:
    from ..viz.overlay import contact_sheet, overlay_panel, sheet_frames, write_video
    on_sheet, sheet = set(sheet_frames(len(pred.frames))), []

    def images():                  # each overlay drawn once, for the PNGs, the contact sheet and the video
        for k, fr in enumerate(pred.frames):
            text = f"flagged: {pred.flag_reasons[k]}".rstrip(": ") if pred.flagged[k] else None
            img = overlay_panel(depth_metres(pred.depth[k]), pred.joints2d[k], scores=pred.scores[k],
                                frame=int(fr), text=text)
            if overlays:
                atomic_write(out / "overlays" / f"{fr:06d}.png", lambda fh: img.save(fh, format="PNG"))
                if k in on_sheet:
                    sheet.append((img, f"frame {int(fr)}"))
            yield img
    if video:
        write_video(out / video, images(), pred.config.fps)
    else:
        for _ in images():
            pass
    if sheet:                      # beside overlays/, so that overlays/*.png stays one file per frame
        img = contact_sheet([i for i, _ in sheet], columns=4, labels=[t for _, t in sheet])
        atomic_write(out / "contact_sheet.png", lambda fh: img.save(fh, format="PNG"))


# ---------------------------------------------------------------- inputs

def _given_masks(masks, shape: tuple) -> list:
    """(F, H, W) or (H, W) bool-like masks checked against the depth's (F, H, W) shape -> a list of F masks."""
    m = np.asarray(masks, dtype=bool)
    m = m[None] if m.ndim == 2 else m
    if m.shape != tuple(shape):
        raise InputError(f"masks are {m.shape} but the depth is {tuple(shape)}: one (H, W) mask per frame")
    return list(m)


def read_inputs(depth, intrinsics=None, masks=None):
    """What `predict` takes -> (camera, frame numbers (F,), depth (F, H, W) as given, masks: a list of
    F given (H, W) masks or None each, skipped ((frame, reason), ...) of unreadable files, the
    recording's frames per second or None (arrays, a single PNG, a folder without one))."""
    if isinstance(depth, (str, Path)):
        rec = read_recording(depth, intrinsics)
        given = [m if h else None for m, h in zip(rec.masks, rec.has_mask)]
        if masks is not None:
            given = _given_masks(masks, rec.depth_mm.shape)
        return rec.cam, rec.frames, rec.depth_mm, given, list(rec.skipped), rec.fps
    d = np.asarray(depth)
    d = d[None] if d.ndim == 2 else d
    if d.ndim != 3 or not (np.issubdtype(d.dtype, np.integer) or np.issubdtype(d.dtype, np.floating)):
        raise InputError(f"depth must be an (F, H, W) array of millimetres (integers) or metres (floats), "
                         f"not {d.dtype} {d.shape}")
    if intrinsics is None:
        raise InputError("depth arrays need intrinsics: an Intrinsics, a dict, a camera JSON or a sensor name")
    cam = load_camera(intrinsics)
    if d.shape[1:] != (cam.height, cam.width):
        raise InputError(f"depth frames are {d.shape[2]}x{d.shape[1]} but the intrinsics say {cam.width}x{cam.height}")
    given = [None] * len(d) if masks is None else _given_masks(masks, d.shape)
    return cam, np.arange(len(d)), d, given, [], None


# ---------------------------------------------------------------- the pipeline

def find_dogs(cam: Intrinsics, frames, depth, given, progress=None):
    """The dog's mask in each frame (`segment.dog_mask`: a given mask wins) -> (positions of the frames with
    a dog, their masks, ((frame, reason), ...) for the others)."""
    keep, masks, skipped = [], [], []
    for k in range(len(frames)):
        try:
            m = dog_mask(depth_metres(depth[k]), cam, given[k])
            if not m.any():
                raise InputError("empty mask: no dog pixels")
            keep.append(k)
            masks.append(m)
        except InputError as e:
            skipped.append((int(frames[k]), str(e)))
        if progress:
            progress(k + 1, len(frames))
    return np.array(keep, dtype=int), masks, skipped


def predict(depth, intrinsics=None, masks=None, *, model=None, prior=None, shape_model=None,
            progress=None, **options) -> Prediction:
    """Depth frames -> `Prediction`.

    depth: an (F, H, W) or (H, W) array (integer millimetres or float metres, 0 = no reading), or a
    recording path (a folder as `rgbddog render` writes, or one 16-bit depth PNG). intrinsics: an
    `Intrinsics`, a dict, a camera JSON path or a sensor name (kinect_v2, ...); for a recording folder
    the default is its intrinsics.json. masks: (F, H, W) bool, or None (a recording's mask/ files where
    present, else `segment.dog_mask` finds the dog). model, prior, shape_model: paths (default: the
    shipped ones, `rgbddog.shipped`) or, for model and prior, loaded objects. progress(stage, done,
    total): called as frames go through each stage. options: `PredictConfig` fields (decoder, flip,
    scales, side_check, refine, shape, warm_start, temporal, fps, frame, batch, device); fps None (the default)
    is the recording's frame rate (fps in its intrinsics.json), else 30."""
    from ..net.infer import predict_frames
    from ..net.model import load_model
    cfg = PredictConfig(**options).validate()
    cam, frames, depth, given, skipped, rec_fps = read_inputs(depth, intrinsics, masks)
    cfg = replace(cfg, fps=resolve_fps(cfg.fps, rec_fps))      # explicit fps, else the recording's, else 30
    n_input = len(frames) + len(skipped)
    # everything that can fail on a bad file fails here, before the long work
    net = model if model is not None and not isinstance(model, (str, Path)) else load_model(model or network_path())
    if cfg.refine != "none":
        from ..body.params import read_dog_spec
        from ..prior.pose_prior import load_prior
        prior = prior if prior is not None and not isinstance(prior, (str, Path)) else load_prior(prior or prior_path())
        if cfg.shape != "estimate":
            read_dog_spec(cfg.shape)
    stage = (lambda name: (lambda done, total: progress(name, done, total))) if progress else (lambda name: None)

    keep, dog_masks, no_dog = find_dogs(cam, frames, depth, given, stage("finding the dog"))
    frames, depth = frames[keep], depth[keep]
    out = predict_frames(net, cam, frames, lambda k: depth_metres(depth[k]), dog_masks, cfg.decoder, cfg.batch,
                         cfg.device, cfg.flip, cfg.scales, cfg.side_check, progress=stage("network"))
    skipped = tuple(sorted(skipped + no_dog + list(out.skipped)))
    if len(out.frames) == 0:
        reasons = "; ".join(f"frame {fr}: {r}" for fr, r in skipped[:3])
        raise InputError(f"no usable frame among {n_input} ({reasons})")
    n = len(out.frames)
    common = dict(frames=out.frames, scores=out.score, network_joints3d=out.joints_cam, network_joints2d=out.uv,
                  mask_area=out.mask_area, skipped=skipped, cam=cam, config=cfg, depth=depth[out.index])
    if cfg.refine == "none":
        common |= _world(cfg, cam, depth[out.index], [dog_masks[i] for i in out.index], out.joints_cam[:, 0])
        return Prediction(joints3d=out.joints_cam, joints2d=out.uv, flagged=np.zeros(n, bool),
                          flag_reasons=("",) * n, **common)

    from ..refine.mesh_align import depth_cloud
    from ..refine.sequence import choose_dog, refine
    dog, coeffs = choose_dog(cfg.shape, out.joints_cam, shape_model or shape_model_path())
    K = (cam.fx, cam.fy, cam.cx, cam.cy)
    clouds = None
    if cfg.refine == "prior+mesh":
        clouds = [depth_cloud(depth_metres(depth[i]), dog_masks[i], K) for i in out.index]
    fit = refine(out.joints_cam, out.uv, K, dog, prior, cfg.refine, clouds, cfg.fit_config(),
                 progress=stage(f"fitting ({cfg.refine})"))
    flagged = fit.flagged             # frames the fit could not use keep the network's joints
    joints = np.where(flagged[:, None, None], out.joints_cam, fit.joints_cam)
    uv = np.where(flagged[:, None, None], out.uv, project(joints, cam))
    reasons = tuple("prediction unusable (NaN or collapsed joints), not refined" if f else "" for f in flagged)
    common |= _world(cfg, cam, depth[out.index], [dog_masks[i] for i in out.index],
                     np.where(flagged[:, None], np.nan, fit.joints_cam[:, 0]))
    return Prediction(joints3d=joints, joints2d=uv, flagged=flagged, flag_reasons=reasons, dog=dog,
                      shape_coefficients=coeffs, fit=fit, **common)
