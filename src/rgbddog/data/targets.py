"""Network inputs and targets of the paper (supplementary Algorithms 1 and 2).

- `crop_transform`: mask bounding box -> crop -> square by symmetric padding
  -> scale to `size` -> pad to size * 293/256 -> back to `size`, as one affine
  map of full-image pixels (u, v) to input pixels: (a u + bx, a v + by).
- `normalise_joints`: J3D256 = transformed (u, v) plus depth coded into
  [0, 255]: the root as min(z, 8 m) / 8 m * 255, the other joints as their
  offset from the root, clipped to +-2 m, to [0, 255].
- `heatmaps`: three Gaussian maps per joint (planes xy, yz, xz of the
  coordinates scaled to the heatmap size), sigma = 1 px; a left/right
  symmetric joint's maps also hold a weaker mode at its mirror joint.
- `decode_argmax`: the paper's reading of the maps (the plane with the
  highest peak gives two coordinates, the next one the third; quarter-pixel
  offset towards the higher neighbour), then every inverse transform back to
  camera space.

Conventions: pixel coordinates are continuous with (0, 0) the centre of the
top-left pixel; map "ab" has coordinate a along columns and b along rows.
The paper floors J256/4 before drawing (J3D64 = floor(J3D256/4) + 1, one
based); we draw at the unfloored position (`quantise=False`, the default,
measured better in the round trip) and offer the paper's way.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.skeleton import MIRROR, NUM_JOINTS
from ..errors import InputError

ROOT_RANGE_MM = 8000.0
OFFSET_RANGE_MM = 2000.0
PLANES = ("xy", "yz", "xz")
_AXES = {"xy": (0, 1), "yz": (1, 2), "xz": (0, 2)}


@dataclass(frozen=True)
class CropTransform:
    """Full-image pixel (u, v) -> network-input pixel (a u + bx, a v + by)."""
    a: float
    bx: float
    by: float
    size: int

    def forward(self, uv: np.ndarray) -> np.ndarray:
        return np.asarray(uv) * self.a + [self.bx, self.by]

    def inverse(self, uv: np.ndarray) -> np.ndarray:
        return (np.asarray(uv) - [self.bx, self.by]) / self.a


def crop_transform(mask: np.ndarray, size: int = 256, pad_ratio: float = 293 / 256) -> CropTransform:
    """Algorithm 1 as an affine map, from the dog's binary mask (H, W)."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        raise InputError("empty dog mask: nothing to crop (is the dog in view, and the mask non-zero?)")
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    w, h = x1 - x0 + 1, y1 - y0 + 1
    side = max(w, h)
    # symmetric padding to a square, then scale to `size`, then pad to size*pad_ratio and scale back
    s1 = size / side
    s2 = 1.0 / pad_ratio
    margin = 0.5 * size * (pad_ratio - 1.0)
    a = s1 * s2
    # pixel centre convention: the crop's first pixel centre is at (x0 - pad, y0 - pad)
    pad_x, pad_y = 0.5 * (side - w), 0.5 * (side - h)
    bx = ((-x0 + pad_x + 0.5) * s1 + margin) * s2 - 0.5
    by = ((-y0 + pad_y + 0.5) * s1 + margin) * s2 - 0.5
    return CropTransform(float(a), float(bx), float(by), size)


def crop_image(depth: np.ndarray, mask: np.ndarray, tf: CropTransform) -> np.ndarray:
    """Masked depth resampled into the (size, size) input by nearest neighbour (depth is never blended
    across a silhouette); 0 outside the dog."""
    masked = np.where(mask, depth, 0.0)
    j, i = np.meshgrid(np.arange(tf.size), np.arange(tf.size))
    src = tf.inverse(np.stack([j, i], -1).reshape(-1, 2))
    u = np.round(src[:, 0]).astype(int)
    v = np.round(src[:, 1]).astype(int)
    ok = (u >= 0) & (u < depth.shape[1]) & (v >= 0) & (v < depth.shape[0])
    out = np.zeros(tf.size * tf.size)
    out[ok] = masked[v[ok], u[ok]]
    return out.reshape(tf.size, tf.size)


def normalise_joints(uv_full: np.ndarray, z_m: np.ndarray, tf: CropTransform, root_range_mm: float = ROOT_RANGE_MM,
                     offset_range_mm: float = OFFSET_RANGE_MM) -> np.ndarray:
    """Algorithm 2: (J, 2) full-image pixels and (J,) camera depths (m) -> J3D256 (J, 3), all in [0, size-1]."""
    xy = tf.forward(uv_full)
    z_mm = np.asarray(z_m, dtype=np.float64) * 1000.0
    top = tf.size - 1
    z = np.empty(len(z_mm))
    z[0] = min(z_mm[0], root_range_mm) / root_range_mm * top
    z[1:] = np.clip((z_mm[1:] - z_mm[0]) / offset_range_mm, -1.0, 1.0) * (top / 2) + top / 2
    return np.concatenate([xy, z[:, None]], 1)


def denormalise_joints(j256: np.ndarray, tf: CropTransform, fx: float, fy: float, cx: float, cy: float,
                       root_range_mm: float = ROOT_RANGE_MM, offset_range_mm: float = OFFSET_RANGE_MM):
    """Inverse of `normalise_joints` and the projection: J3D256 (J, 3) -> (joints_cam (J, 3) m, uv_full (J, 2))."""
    top = tf.size - 1
    uv = tf.inverse(j256[:, :2])
    z_root = j256[0, 2] / top * root_range_mm
    z = np.empty(len(j256))
    z[0] = z_root
    z[1:] = (j256[1:, 2] - top / 2) / (top / 2) * offset_range_mm + z_root
    z = z / 1000.0
    cam = np.stack([(uv[:, 0] - cx) / fx * z, (uv[:, 1] - cy) / fy * z, z], -1)
    return cam, uv


def heatmaps(j256: np.ndarray, input_size: int = 256, heatmap_size: int = 64, sigma: float = 1.0,
             mirror_peak: float = 0.5, quantise: bool = False) -> np.ndarray:
    """(J, 3) J3D256 -> (3 J, hm, hm) maps, ordered joint-major: [j0_xy, j0_yz, j0_xz, j1_xy, ...]."""
    scale = heatmap_size / input_size
    p = (np.asarray(j256) + 0.5) * scale - 0.5        # pixel centres stay centres
    if quantise:
        p = np.floor(np.asarray(j256) * scale)
    g = np.arange(heatmap_size)
    maps = np.zeros((NUM_JOINTS, 3, heatmap_size, heatmap_size))
    for k, plane in enumerate(PLANES):
        a, b = _AXES[plane]
        ga = np.exp(-0.5 * ((g[None, :] - p[:, a, None]) / sigma) ** 2)     # (J, hm) along columns
        gb = np.exp(-0.5 * ((g[None, :] - p[:, b, None]) / sigma) ** 2)     # along rows
        own = gb[:, :, None] * ga[:, None, :]
        mirror = own[MIRROR] * mirror_peak
        sym = (MIRROR != np.arange(NUM_JOINTS))[:, None, None]
        maps[:, k] = np.where(sym, np.maximum(own, mirror), own)
    return maps.reshape(3 * NUM_JOINTS, heatmap_size, heatmap_size)


def _peak(hm: np.ndarray) -> tuple[float, float, float]:
    """Argmax of one map with the quarter-pixel offset towards the higher neighbour -> (col, row, value)."""
    r, c = np.unravel_index(np.argmax(hm), hm.shape)
    val = hm[r, c]
    col, row = float(c), float(r)
    if 0 < c < hm.shape[1] - 1:
        col += 0.25 * np.sign(hm[r, c + 1] - hm[r, c - 1])
    if 0 < r < hm.shape[0] - 1:
        row += 0.25 * np.sign(hm[r + 1, c] - hm[r - 1, c])
    return col, row, float(val)


def decode_argmax(maps: np.ndarray, input_size: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """(3 J, hm, hm) -> (J3D256 (J, 3), score (J,)). Per joint the plane with the highest peak
    gives its two coordinates, the plane with the second highest the missing one."""
    hm = maps.shape[-1]
    scale = input_size / hm
    maps = maps.reshape(NUM_JOINTS, 3, hm, hm)
    out = np.zeros((NUM_JOINTS, 3))
    score = np.zeros(NUM_JOINTS)
    for j in range(NUM_JOINTS):
        peaks = [_peak(maps[j, k]) for k in range(3)]
        order = np.argsort([-p[2] for p in peaks], kind="stable")
        coords = [None, None, None]
        for k in order:
            a, b = _AXES[PLANES[k]]
            col, row, _ = peaks[k]
            for axis, val in ((a, col), (b, row)):
                if coords[axis] is None:
                    coords[axis] = val
        out[j] = [(c + 0.5) * scale - 0.5 for c in coords]
        score[j] = peaks[order[0]][2]
    return out, score
