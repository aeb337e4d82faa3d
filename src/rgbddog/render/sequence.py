"""Render a motion from a fixed camera to a recording (`io.recording`), as `rgbddog render` does.

DIR/depth/NNNNNN.png  uint16 millimetres, 0 = no reading (NNNNNN = BVH frame index)
DIR/mask/NNNNNN.png   uint8, 255 = dog
DIR/intrinsics.json   width, height, fx, fy, cx, cy, fps (the frames written per second of the motion)
                      and the camera pose (world -> camera)
DIR/gt.csv            frame, in_view, then per joint x, y, z (camera frame, metres) and u, v (pixels)
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..body.dog import Dog
from ..body.motion import Motion
from ..body.rotations import quat_to_matrix
from ..camera import Intrinsics, orbit_pose, project
from ..errors import InputError
from ..io.joints_csv import write_gt
from ..io.recording import write_frame, write_intrinsics
from .frames import joints_in_view, render_views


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


def recording_rate(frame_time: float, step: int) -> float | None:
    """Frames per second of a recording of every `step`-th motion frame (frame_time seconds apart);
    None for a motion without a usable frame time (<= 0 or not finite)."""
    if not (np.isfinite(frame_time) and frame_time > 0):
        return None
    return 1.0 / (frame_time * step)


def parse_cam_pose(text: str) -> tuple[float, float, float]:
    """'AZ,EL,DIST' -> (azimuth deg, elevation deg, distance m)."""
    try:
        az, el, dist = (float(x) for x in text.split(","))
    except ValueError:
        raise InputError(f"--cam-pose '{text}' must be three numbers AZ,EL,DIST") from None
    return az, el, dist


def motion_camera(motion: Motion, azimuth_deg: float, elevation_deg: float, distance: float):
    """A camera on a sphere round the motion's mean root position: azimuth from the dog's heading in the
    first frame (90 = its left), elevation up, distance in metres -> (R, t) world -> camera."""
    fwd = quat_to_matrix(motion.quats[0, 0]) @ np.array([0.0, 0.0, 1.0])
    heading = float(np.arctan2(fwd[0], fwd[2]))
    return orbit_pose(motion.root_pos.mean(0), heading, azimuth_deg, elevation_deg, distance)


def render_sequence(dog: Dog, motion: Motion, cam: Intrinsics, R: np.ndarray, t: np.ndarray, frames: range,
                    out_dir: Path, props=(), progress=None, noise: str = "none", seed: int = 0,
                    fps: float | None = None) -> int:
    """Render every frame (`render.frames.render_views`) and write the recording; returns how many had
    every joint in view. noise: as render_views, kinect_v2 seeded per frame by (seed, frame); fps: the
    recording's frames per second for intrinsics.json (None: not written)."""
    out_dir = Path(out_dir)
    idx = np.asarray(list(frames))
    jc = motion.joints()[idx] @ R.T + t                  # checked before any file is written
    if not joints_in_view(jc, project(jc, cam), cam).any():
        raise InputError("the dog is outside the camera's view in every frame; check --cam-pose (azimuth, "
                         "elevation, distance) and the motion")
    in_view, joints, uv = [], [], []
    views = render_views(dog, motion, idx, cam, [(R, t)], props, noise,
                         noise_rng=lambda f, c: np.random.default_rng([seed, f]))
    for k, v in enumerate(views):
        write_frame(out_dir, v.frame, v.depth, v.mask)
        in_view.append(v.in_view)
        joints.append(v.joints_cam)
        uv.append(v.uv)
        if progress is not None:
            progress(k + 1, len(idx))
    write_intrinsics(out_dir, cam, R, t, fps)
    write_gt(out_dir / "gt.csv", idx, in_view, joints, uv)
    return int(sum(in_view))


def render_motion_file(dog_spec: str, motion_path, out_dir: Path, camera=None, cam_pose: str = "90,15,3",
                       frames: str | None = None, noise: str = "none", seed: int = 0, progress=None) -> tuple[int, int]:
    """`rgbddog render`: a BVH (frame 0 neutral) on the dog `dog_spec` (a preset or params JSON, shaping
    the flesh on the file's own skeleton), seen from `cam_pose` 'AZ,EL,DIST' round its mean root position
    -> the recording in out_dir, its fps the BVH's frame rate over the frame step. Returns (frames written,
    frames with every joint in view)."""
    from ..body.params import load_params
    from ..camera import load_camera
    from ..io.bvh import read_bvh
    from ..motion.bind import dog_for_motion
    az, el, dist = parse_cam_pose(cam_pose)
    cam = load_camera(camera)
    params = load_params(dog_spec)
    motion = read_bvh(motion_path)
    idx = parse_frames(frames, motion.num_frames)
    dog, motion = dog_for_motion(motion, params)
    R, t = motion_camera(motion, az, el, dist)
    fps = recording_rate(motion.frame_time, idx.step)
    n_in = render_sequence(dog, motion, cam, R, t, idx, Path(out_dir), progress=progress, noise=noise, seed=seed,
                           fps=fps)
    return len(idx), n_in
