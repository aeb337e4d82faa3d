"""A dog mask from the depth image alone, for recordings without masks.

A simple, documented fallback (not a learnt segmenter): back-project the valid
pixels, fit the floor as the dominant plane (RANSAC over points in the lower half
of the image), drop everything within `floor_margin` of it or beyond `max_depth`,
and keep the largest connected blob. It works for a dog standing on a visible
floor with nothing else nearby; a person or furniture next to the dog can be
picked instead, so give masks (`mask/`) when you have them.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..camera import back_project
from ..errors import InputError


def ransac_plane(points: np.ndarray, rng: np.random.Generator, iters: int = 200, tol: float = 0.02):
    """The plane through 3 of the (N, 3) points that has the most points within `tol` (m) -> (unit normal
    n, offset d, inliers (N,) bool) with n.p + d = 0, or None when every sample was degenerate."""
    best, best_count = None, 0
    for _ in range(iters):
        a, b, c = points[rng.choice(len(points), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            continue
        n = n / norm
        d = -n @ a
        inliers = np.abs(points @ n + d) < tol
        count = int(inliers.sum())
        if count > best_count:
            best, best_count = (n, d, inliers), count
    return best


def lsq_plane(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares plane through (N >= 3, 3) points -> (centroid (3,), unit normal (3,), sign arbitrary)."""
    c = points.mean(0)
    return c, np.linalg.svd(points - c, full_matrices=False)[2][-1]


def fit_floor(points: np.ndarray, rng: np.random.Generator, iters: int = 200, tol: float = 0.02):
    """RANSAC plane through (N, 3) points -> (unit normal n, offset d) with n.p + d = 0, or None when
    fewer than 50 points or under 20% of them lie on the best plane."""
    if len(points) < 50:
        return None
    best = ransac_plane(points, rng, iters, tol)
    return best[:2] if best is not None and best[2].sum() > 0.2 * len(points) else None


def floor_candidates(depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, rng: np.random.Generator,
                     exclude: np.ndarray | None = None, max_depth: float = 6.0, sample: int = 5000) -> np.ndarray:
    """Where to look for the floor: the back-projected valid readings (0 < z < max_depth, metres) of the
    image's lower half, minus the (H, W) bool `exclude` -> (N, 3) camera points, at most `sample` (random)."""
    H, W = depth_m.shape
    v, u = np.mgrid[0:H, 0:W]
    use = (depth_m > 0) & (depth_m < max_depth) & (v > H / 2)
    if exclude is not None:
        use &= ~exclude
    pts = back_project(u[use], v[use], depth_m[use], fx, fy, cx, cy)
    return pts[rng.choice(len(pts), sample, replace=False)] if len(pts) > sample else pts


def mask_from_depth(depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, max_depth: float = 6.0,
                    floor_margin: float = 0.03, seed: int = 0) -> np.ndarray:
    """(H, W) depth in metres (0 = no reading), OpenCV intrinsics -> (H, W) bool mask of the largest object
    standing on the floor."""
    H, W = depth_m.shape
    valid = (depth_m > 0) & (depth_m < max_depth)
    if not valid.any():
        raise InputError("no valid depth readings in the frame: cannot find the dog")
    v, u = np.mgrid[0:H, 0:W]
    pts = back_project(u, v, depth_m, fx, fy, cx, cy)
    rng = np.random.default_rng(seed)
    plane = fit_floor(floor_candidates(depth_m, fx, fy, cx, cy, rng, max_depth=max_depth), rng)
    keep = valid.copy()
    if plane is not None:
        n, d = plane if plane[1] > 0 else (-plane[0], -plane[1])      # the camera (origin) on the positive side
        keep &= pts @ n + d > floor_margin
    labels, count = ndimage.label(keep)
    if count == 0:
        raise InputError("nothing stands above the floor in this frame: cannot find the dog (give a mask)")
    sizes = ndimage.sum(keep, labels, range(1, count + 1))
    return labels == (1 + int(np.argmax(sizes)))
