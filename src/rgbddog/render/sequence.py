"""Render a motion from a fixed camera to the files `rgbddog render` writes.

DIR/depth/NNNNNN.png  uint16 millimetres, 0 = no reading (NNNNNN = BVH frame index)
DIR/mask/NNNNNN.png   uint8, 255 = dog
DIR/intrinsics.json   width, height, fx, fy, cx, cy and the camera pose (world -> camera)
DIR/gt.csv            frame, in_view, then per joint x, y, z (camera frame, metres) and u, v (pixels)
"""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..body.dog import Dog
from ..body.kinematics import forward_kinematics, linear_blend_skinning
from ..errors import InputError
from ..io.bvh import Motion
from ..io.files import atomic_write, atomic_write_text
from ..io.joints_csv import GT_FIELDS, GT_PREFIX, header
from .camera import Intrinsics, intrinsics_dict, project
from .noise import apply_kinect_v2
from .scene import render_depth


def depth_png(depth_m: np.ndarray) -> bytes:
    """Depth in metres -> 16-bit PNG bytes in millimetres (0 stays 0, clipped at 65.535 m)."""
    from PIL import Image
    mm = np.clip(np.round(depth_m * 1000.0), 0, 65535).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(mm).save(buf, format="PNG")
    return buf.getvalue()


def mask_png(mask: np.ndarray) -> bytes:
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray((mask.astype(np.uint8) * 255)).save(buf, format="PNG")
    return buf.getvalue()


def parse_frames(spec: str | None, num_frames: int) -> range:
    """'START:STOP:STEP' (any part may be empty; STOP past the end means the end) -> frame indices."""
    if not spec:
        return range(num_frames)
    parts = spec.split(":")
    if len(parts) > 3:
        raise InputError(f"--frames '{spec}' must be START:STOP:STEP")
    try:
        vals = [int(p) if p.strip() else None for p in parts] + [None] * (3 - len(parts))
    except ValueError:
        raise InputError(f"--frames '{spec}' must be integers START:STOP:STEP") from None
    start, stop, step = vals
    start = 0 if start is None else start
    stop = num_frames if stop is None else min(stop, num_frames)
    step = 1 if step is None else step
    if start < 0 or step < 1 or start >= num_frames:
        raise InputError(f"--frames '{spec}': need 0 <= START < {num_frames} frames and STEP >= 1")
    return range(start, stop, step)


def gt_header() -> list[str]:
    return header(GT_PREFIX, GT_FIELDS)


NOISE_MODELS = ("none", "kinect_v2", "structured_light")


def render_sequence(dog: Dog, motion: Motion, cam: Intrinsics, R: np.ndarray, t: np.ndarray, frames: range,
                    out_dir: Path, props=(), progress=None, noise: str = "none", seed: int = 0) -> int:
    """Render the frames; returns how many had every joint inside the image.
    noise: "none" (clean), "kinect_v2" (render.noise, seeded per frame by (seed, frame))
    or "structured_light" (render.structured_light)."""
    if noise not in NOISE_MODELS:
        raise InputError(f"noise model '{noise}' is not one of {', '.join(NOISE_MODELS)}")
    out_dir = Path(out_dir)
    idx = np.asarray(list(frames))
    joints, transforms = forward_kinematics(motion.offsets, motion.quats[idx], motion.root_pos[idx],
                                            motion.translations[idx])
    joints_cam = joints @ R.T + t
    uv = project(joints_cam, cam)
    joint_in = ((uv[..., 0] >= 0) & (uv[..., 0] <= cam.width - 1) & (uv[..., 1] >= 0) & (uv[..., 1] <= cam.height - 1)
                & (joints_cam[..., 2] > 0))
    if not joint_in.any():
        raise InputError("the dog is outside the camera's view in every frame; check --cam-pose (azimuth, "
                         "elevation, distance) and the motion")
    inside = joint_in.all(-1)
    rows = []
    for k, f in enumerate(idx):
        verts = linear_blend_skinning(dog.vertices_common, dog.weights, transforms[k:k + 1], dog.rest_joints)[0]
        depth, mask = render_depth(verts, dog.faces, cam, R, t, props, structured_light=noise == "structured_light")
        if noise == "kinect_v2":
            depth = apply_kinect_v2(depth, cam.fx, cam.fy, cam.cx, cam.cy, np.random.default_rng([seed, int(f)]))
        name = f"{f:06d}.png"
        atomic_write(out_dir / "depth" / name, lambda fh: fh.write(depth_png(depth)))
        atomic_write(out_dir / "mask" / name, lambda fh: fh.write(mask_png(mask)))
        vals = np.concatenate([joints_cam[k], uv[k]], -1).reshape(-1)
        rows.append(f"{f},{int(inside[k])}," + ",".join(f"{v:.6f}" for v in vals))
        if progress is not None:
            progress(k + 1, len(idx))
    atomic_write_text(out_dir / "intrinsics.json", json.dumps(intrinsics_dict(cam, R, t), indent=2) + "\n")
    atomic_write_text(out_dir / "gt.csv", ",".join(gt_header()) + "\n" + "\n".join(rows) + "\n")
    return int(inside.sum())
