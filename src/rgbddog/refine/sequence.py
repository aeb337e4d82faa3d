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

from pathlib import Path

import numpy as np

from ..body.dog import Dog
from ..body.params import dog_from_spec
from ..body.rotations import matrix_to_quat, quat_multiply
from ..body.shape_model import ShapeModel
from ..errors import InputError
from ..body.motion import Motion
from ..io.bvh import write_bvh
from ..files import atomic_write_text
from .config import REFINE_MODES, FitConfig
from .fit import FitResult, PriorFitter, bad_frames
from .shape import estimate_dog

CAM_TO_Y_UP = np.diag([1.0, -1.0, -1.0, 1.0])    # camera -> y-up: 180 degrees about x, as a (4, 4) rigid map


def world_transform(cam_to_world: np.ndarray | None) -> np.ndarray:
    """The (4, 4) camera -> world map the BVH and glTF are written in: cam_to_world, or the y-up turn."""
    return CAM_TO_Y_UP if cam_to_world is None else np.asarray(cam_to_world)


def choose_dog(shape: str, joints_cam: np.ndarray, shape_model_path) -> tuple[Dog, np.ndarray | None]:
    """'estimate' (bones of the predicted joints -> shape model), a preset name, a params JSON or a
    predict shape.json (`body.params.dog_from_spec`) -> (dog, shape coefficients or None)."""
    if shape == "estimate":
        model = ShapeModel.load(shape_model_path)
        return estimate_dog(model, joints_cam, ~bad_frames(joints_cam))
    return dog_from_spec(shape, shape_model_path)


def refine(joints_cam, uv, cam, dog: Dog, prior, mode: str, clouds=None, cfg: FitConfig = FitConfig(),
           progress=None) -> FitResult:
    """Predicted joints (F, 43, 3), pixels (F, 43, 2), cam (fx, fy, cx, cy) -> the prior fit
    (mode 'prior') or the prior fit with mesh alignment to per-frame clouds (mode 'prior+mesh')."""
    if mode not in REFINE_MODES[1:]:
        raise InputError(f"unknown refinement '{mode}'; choose from {', '.join(REFINE_MODES)}")
    if mode == "prior+mesh" and clouds is None:
        raise InputError("--refine prior+mesh needs the depth frames")
    fitter = PriorFitter(prior, dog, cfg)
    return fitter.fit(joints_cam, uv, cam, clouds=clouds if mode == "prior+mesh" else None, progress=progress)


def _filled(a: np.ndarray, ok: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Frames not ok take the last ok frame's values (the fallback before the first)."""
    out = np.empty_like(a)
    last = fallback
    for f in range(len(a)):
        last = a[f] if ok[f] else last
        out[f] = last
    return out


def _filled_motion(dog: Dog, fit: FitResult):
    """(quats (F, 43, 4), root positions (F, 3), translations (F, 43, 3)) in the camera frame, flagged
    frames repeating the previous pose (the neutral stance before the first good frame)."""
    ok = ~fit.flagged
    return (_filled(fit.quats, ok, dog.neutral_quats), _filled(fit.joints_cam[:, 0], ok, np.zeros(3)),
            _filled(fit.translations, ok, np.zeros((43, 3))))


def write_skeleton_bvh(path: Path, dog: Dog, fit: FitResult, frame_time: float,
                       cam_to_world: np.ndarray | None = None) -> None:
    """The fitted skeleton as BVH: y-up (the 180-degree turn, see the module doc), or in the world frame
    of cam_to_world ((4, 4) rigid, metres) when given; flagged frames repeat the previous pose."""
    q, root, t = _filled_motion(dog, fit)
    T = world_transform(cam_to_world)
    q[:, 0] = quat_multiply(np.broadcast_to(matrix_to_quat(T[:3, :3]), q[:, 0].shape), q[:, 0])
    write_bvh(path, Motion(dog.offsets, q, root @ T[:3, :3].T + T[:3, 3], t, frame_time))


def write_animation_glb(path: Path, dog: Dog, fit: FitResult, frame_time: float,
                        cam_to_world: np.ndarray | None = None) -> None:
    """The fitted dog, skinned mesh and skeleton animated over the sequence, as binary glTF (io.gltf):
    under the 180-degree turn, or under cam_to_world ((4, 4) rigid, metres) when given."""
    from ..io.gltf import write_glb
    q, root, t = _filled_motion(dog, fit)
    write_glb(path, dog.vertices_common, dog.faces, dog.weights, dog.offsets, q, root, t, frame_time,
              to_world=cam_to_world)


def write_meshes(out_dir: Path, dog: Dog, fit: FitResult, frames: np.ndarray) -> int:
    """One OBJ per fitted frame (camera frame) -> the number written."""
    from ..io.export import obj_text
    n = 0
    for k in np.flatnonzero(~fit.flagged):
        verts = dog.pose(fit.quats[k:k + 1], fit.joints_cam[k:k + 1, 0], fit.translations[k:k + 1])[0]
        atomic_write_text(out_dir / f"{int(frames[k]):06d}.obj", obj_text(verts, dog.faces))
        n += 1
    return n
