"""A structured-light depth sensor, in the spirit of the InteriorNet Kinect model the paper used.

A projector sits `baseline` metres to the camera's right (+x, same
orientation) and casts a fixed pseudo-random dot pattern. The camera's
infrared image is that pattern shifted by each pixel's disparity
d = fx * baseline / z; depth is recovered by block matching (7 x 7 windows,
sum of absolute differences, 1/8-pixel disparity steps near the true value)
against the reference pattern, so windows that straddle a depth edge give
mixed disparities, and depth is quantised in disparity (coarser with
distance, as on a Kinect v1). Surfaces the projector cannot see (shadows cast
by the dog and the props along the baseline) and windows without enough dots
give no reading. Slow: about 0.23 s per 512 x 424 frame (docs/benchmarks.md).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..camera import back_project
from .raster import rasterize

BASELINE = 0.075          # m, Kinect v1 projector-camera distance
SUBPIXEL = 8              # disparity steps per pixel
SEARCH = 2.0              # +- pixels searched around the true disparity
WINDOW = 3                # half window: 7 x 7
MIN_DOTS = 3              # dots a window needs to be matched


def dot_pattern(height: int, width: int, seed: int = 1234, density: float = 0.12) -> np.ndarray:
    """The projector's fixed random dot image, slightly blurred (float, 0..1)."""
    rng = np.random.default_rng(seed)
    dots = (rng.random((height, width)) < density).astype(np.float64)
    k = np.array([0.25, 0.5, 0.25])
    dots = np.apply_along_axis(lambda r: np.convolve(r, k, mode="same"), 1, dots)
    return np.apply_along_axis(lambda c: np.convolve(c, k, mode="same"), 0, dots)


@njit(cache=True)
def _sample(P, y, x):
    """Pattern value at a fractional column x (linear interpolation), 0 outside."""
    W = P.shape[1]
    if x < 0 or x > W - 1:
        return 0.0
    x0 = int(x)
    f = x - x0
    x1 = min(x0 + 1, W - 1)
    return (1 - f) * P[y, x0] + f * P[y, x1]


@njit(cache=True)
def _match(disp, valid, P, min_dots):
    """Block matching around the true disparity; returns the estimated disparity (0 = no match)."""
    H, W = disp.shape
    r = WINDOW
    out = np.zeros((H, W))
    # the infrared image: what each camera pixel sees of the pattern
    ir = np.zeros((H, W))
    for y in range(H):
        for x in range(W):
            if valid[y, x]:
                ir[y, x] = _sample(P, y, x - disp[y, x])
    steps = int(2 * SEARCH * SUBPIXEL) + 1
    for y in range(r, H - r):
        for x in range(r, W - r):
            if not valid[y, x]:
                continue
            dots = 0
            for dy in range(-r, r + 1):
                for dx in range(-r, r + 1):
                    if ir[y + dy, x + dx] > 0.2:
                        dots += 1
            if dots < min_dots:
                continue
            d0 = disp[y, x]
            best, best_cost = 0.0, 1e18
            for s in range(steps):
                d = d0 - SEARCH + s / SUBPIXEL
                cost = 0.0
                for dy in range(-r, r + 1):
                    for dx in range(-r, r + 1):
                        cost += abs(ir[y + dy, x + dx] - _sample(P, y + dy, x + dx - d))
                if cost < best_cost:
                    best_cost, best = cost, d
            out[y, x] = best
    return out


def structured_light_depth(points_cam: np.ndarray, faces: np.ndarray, labels: np.ndarray, cam,
                           baseline: float = BASELINE, pattern: np.ndarray | None = None,
                           range_min: float = 0.5, range_max: float = 4.5) -> np.ndarray:
    """Scene in camera coordinates (V, 3) with faces and labels -> sensor depth (H, W), metres, 0 = none."""
    depth, _ = rasterize(points_cam, faces, labels, cam)
    proj_depth, _ = rasterize(points_cam - [baseline, 0.0, 0.0], faces, labels, cam)
    H, W = depth.shape
    valid = depth > 0
    # shadows: the projector must see the point the camera sees
    v, u = np.nonzero(valid)
    z = depth[v, u]
    X = back_project(u, v, z, cam.fx, cam.fy, cam.cx, cam.cy) - [baseline, 0.0, 0.0]
    up = np.round(cam.fx * X[:, 0] / X[:, 2] + cam.cx).astype(int)
    vp = np.round(cam.fy * X[:, 1] / X[:, 2] + cam.cy).astype(int)
    inside = (up >= 0) & (up < W) & (vp >= 0) & (vp < H)
    lit = np.zeros(len(z), dtype=bool)
    lit[inside] = proj_depth[vp[inside], up[inside]] > X[inside, 2] - 0.01 - 0.01 * X[inside, 2]
    valid[v[~lit], u[~lit]] = False
    disp = np.where(valid, cam.fx * baseline / np.where(valid, depth, 1.0), 0.0)
    P = dot_pattern(H, W) if pattern is None else pattern
    est = _match(disp, valid, P, MIN_DOTS)
    out = np.where(est > 0, cam.fx * baseline / np.maximum(est, 1e-6), 0.0)
    out[(out < range_min) | (out > range_max)] = 0.0
    return np.round(out * 1000.0) / 1000.0
