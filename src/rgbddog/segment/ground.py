"""The floor of a recording and the gravity-aligned frame it gives (`rgbddog predict --frame floor`).

`floor_plane` fits the floor once per recording: in up to 10 evenly spaced frames, the valid depth
points of the lower half of the image minus the (slightly grown) dog mask, back-projected, get a
RANSAC plane (`floor.floor_candidates`, `floor.fit_floor`) refined by least squares on its inliers; the recording's plane is
the median over those frames. `floor_frame` turns it into the rigid map camera -> floor frame.

Floor frame (metres, right-handed): y up (the floor normal, against gravity, on the camera's side of
the floor), the floor at y = 0, the origin on the floor below the dog's mean root position, and -z
the camera's viewing direction projected on the floor (the camera looks along -z, as in glTF/OpenGL;
x is then the camera's right, levelled). With a level camera it is the camera frame turned 180
degrees about x and shifted down to the floor.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..camera import Intrinsics
from .floor import fit_floor, floor_candidates, lsq_plane

MAX_FRAMES = 10        # frames fitted per recording
SAMPLE = 5000          # points per frame for RANSAC
MAX_DEPTH = 6.0        # m, farther readings are ignored
INLIER_TOL = 0.02      # m, RANSAC and refit inlier distance


def _refit(points: np.ndarray, n: np.ndarray, d: float) -> tuple[np.ndarray, float]:
    """Least-squares plane through the (N, 3) points within INLIER_TOL of n.p + d = 0 -> (n, d),
    n turned so that d >= 0 (the camera, at the origin, on the positive side)."""
    inl = points[np.abs(points @ n + d) < INLIER_TOL]
    if len(inl) >= 3:
        c, m = lsq_plane(inl)
        n = m if m @ n >= 0 else -m
        d = -n @ c
    return (n, float(d)) if d >= 0 else (-n, -float(d))


def _frame_plane(depth_m: np.ndarray, mask: np.ndarray | None, cam: Intrinsics, rng: np.random.Generator):
    """(H, W) depth in metres, (H, W) bool dog mask or None -> (n (3,), d) of the floor in this frame, or None."""
    dog = None if mask is None else ndimage.binary_dilation(np.asarray(mask, bool), iterations=3)
    pts = floor_candidates(depth_m, cam.fx, cam.fy, cam.cx, cam.cy, rng, dog, MAX_DEPTH, SAMPLE)
    plane = fit_floor(pts, rng, tol=INLIER_TOL)
    return None if plane is None else _refit(pts, *plane)


def floor_plane(depth_frames_m, masks, cam: Intrinsics, seed: int = 0):
    """The recording's floor: depth_frames_m (F, H, W) metres (0 = no reading), masks (F, H, W) bool of
    the dog (or None) -> (unit normal n (3,), offset d) with n.p + d = 0 for camera-frame points p
    (metres), n pointing to the camera's side (d > 0); None when no frame shows a floor."""
    F = len(depth_frames_m)
    rng = np.random.default_rng(seed)
    planes = []
    for k in np.unique(np.linspace(0, F - 1, min(MAX_FRAMES, F)).round().astype(int)):
        p = _frame_plane(np.asarray(depth_frames_m[k], float), None if masks is None else masks[k], cam, rng)
        if p is not None:
            planes.append(np.r_[p[0], p[1]])
    if not planes:
        return None
    med = np.median(np.array(planes), axis=0)
    norm = np.linalg.norm(med[:3])
    return (med[:3] / norm, float(med[3] / norm)) if norm > 1e-9 else None


def floor_frame(normal: np.ndarray, d: float, root_cam: np.ndarray) -> np.ndarray:
    """Floor plane (n (3,), d; n.p + d = 0, n towards the camera) and the dog's mean root (3,), camera
    frame metres -> (4, 4) rigid map camera -> floor frame (see the module doc): p_floor = T @ [p_cam, 1]."""
    y = np.asarray(normal, float) / np.linalg.norm(normal)
    view = np.array([0.0, 0.0, 1.0]) - y[2] * y          # the optical axis projected on the floor
    if np.linalg.norm(view) < 1e-6:                     # camera looking straight down: use its up (-y)
        view = np.array([0.0, -1.0, 0.0]) - (-y[1]) * y
    z = -view / np.linalg.norm(view)
    R = np.stack([np.cross(y, z), y, z])                # rows: the floor frame's axes in camera coordinates
    origin = root_cam - (y @ root_cam + d) * y          # on the floor below the root
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ origin
    return T
