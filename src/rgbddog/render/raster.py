"""Z-buffer triangle rasteriser for depth and labels (numba, CPU, headless).

Each pixel gets the depth (camera z, metres) of the nearest triangle whose
interior covers the pixel centre, and that triangle's label (e.g. 1 = dog,
2 = floor, 3 = props; 0 = nothing). Depth is interpolated perspective-
correctly (1/z is linear in the image). Triangles are clipped at the near
plane by dropping those with a vertex behind it (scene geometry is far from
the camera, so nothing visible is lost in practice).
"""
from __future__ import annotations

import numpy as np
from numba import njit

NEAR = 0.05   # metres


@njit(cache=True, fastmath=True)
def _raster(uv, z, faces, labels, width, height, depth, label_img):
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        za, zb, zc = z[a], z[b], z[c]
        if za < NEAR or zb < NEAR or zc < NEAR:
            continue
        xa, ya = uv[a, 0], uv[a, 1]
        xb, yb = uv[b, 0], uv[b, 1]
        xc, yc = uv[c, 0], uv[c, 1]
        area = (xb - xa) * (yc - ya) - (xc - xa) * (yb - ya)
        if abs(area) < 1e-12:
            continue
        x0 = max(int(np.ceil(min(xa, min(xb, xc)))), 0)
        x1 = min(int(np.floor(max(xa, max(xb, xc)))), width - 1)
        y0 = max(int(np.ceil(min(ya, min(yb, yc)))), 0)
        y1 = min(int(np.floor(max(ya, max(yb, yc)))), height - 1)
        if x0 > x1 or y0 > y1:
            continue
        inv = 1.0 / area
        ia, ib, ic = 1.0 / za, 1.0 / zb, 1.0 / zc
        for y in range(y0, y1 + 1):
            for x in range(x0, x1 + 1):
                w0 = ((xb - x) * (yc - y) - (xc - x) * (yb - y)) * inv
                w1 = ((xc - x) * (ya - y) - (xa - x) * (yc - y)) * inv
                w2 = 1.0 - w0 - w1
                if w0 < 0 or w1 < 0 or w2 < 0:
                    continue
                zi = 1.0 / (w0 * ia + w1 * ib + w2 * ic)
                if zi < depth[y, x]:
                    depth[y, x] = zi
                    label_img[y, x] = labels[f]


def rasterize(points_cam: np.ndarray, faces: np.ndarray, labels: np.ndarray, cam) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame vertices (V, 3), faces (F, 3), per-face labels (F,) ->
    (depth (H, W) metres, 0 where empty; labels (H, W) uint8)."""
    pts = np.ascontiguousarray(points_cam, dtype=np.float64)
    z = pts[:, 2].copy()
    safe = np.where(z > NEAR, z, 1.0)
    uv = np.stack([cam.fx * pts[:, 0] / safe + cam.cx, cam.fy * pts[:, 1] / safe + cam.cy], -1)
    depth = np.full((cam.height, cam.width), np.inf)
    label_img = np.zeros((cam.height, cam.width), dtype=np.uint8)
    _raster(uv, z, np.ascontiguousarray(faces, dtype=np.int64), np.ascontiguousarray(labels, dtype=np.uint8),
            cam.width, cam.height, depth, label_img)
    depth[~np.isfinite(depth)] = 0.0
    return depth, label_img
