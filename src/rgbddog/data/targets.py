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
- `denormalise_joints`: every inverse transform back to full-image pixels and
  camera space (the decoders that read the maps are in `net/decode.py`).
- `depth_input`: the network's input channels from a depth crop.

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
from ..camera import back_project
from ..errors import InputError

ROOT_RANGE_MM = 8000.0
OFFSET_RANGE_MM = 2000.0
PLANES = ("xy", "yz", "xz")
# per plane: the axes along its columns and rows
PLANE_AXES = {"xy": (0, 1), "yz": (1, 2), "xz": (0, 2)}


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
    return box_crop_transform(xs.min(), xs.max(), ys.min(), ys.max(), size, pad_ratio)


def box_crop_transform(x0: float, x1: float, y0: float, y1: float, size: int = 256,
                       pad_ratio: float = 293 / 256) -> CropTransform:
    """Algorithm 1 from the mask's bounding box: first and last column x0, x1 and row y0, y1 (pixels,
    inclusive; fractional boxes allowed, as training's `net.train.segmenter_box` uses)."""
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
                     offset_range_mm: float = OFFSET_RANGE_MM, ref_depth_m: float | None = None) -> np.ndarray:
    """Algorithm 2: (J, 2) full-image pixels and (J,) camera depths (m) -> J3D256 (J, 3), all in [0, size-1].

    With `ref_depth_m` (our "relative" coding) every joint, the root included, is coded as its offset
    from that reference depth (the median depth of the dog's pixels), clipped to +-offset_range_mm:
    the root then has the offsets' resolution instead of 1/255 of 8 m."""
    xy = tf.forward(uv_full)
    z_mm = np.asarray(z_m, dtype=np.float64) * 1000.0
    top = tf.size - 1
    z = np.empty(len(z_mm))
    if ref_depth_m is None:
        z[0] = min(z_mm[0], root_range_mm) / root_range_mm * top
        z[1:] = np.clip((z_mm[1:] - z_mm[0]) / offset_range_mm, -1.0, 1.0) * (top / 2) + top / 2
    else:
        z[:] = np.clip((z_mm - ref_depth_m * 1000.0) / offset_range_mm, -1.0, 1.0) * (top / 2) + top / 2
    return np.concatenate([xy, z[:, None]], 1)


def denormalise_joints(j256: np.ndarray, tf: CropTransform, fx: float, fy: float, cx: float, cy: float,
                       root_range_mm: float = ROOT_RANGE_MM, offset_range_mm: float = OFFSET_RANGE_MM,
                       ref_depth_m: float | None = None):
    """Inverse of `normalise_joints` and the projection: J3D256 (J, 3) -> (joints_cam (J, 3) m, uv_full (J, 2))."""
    top = tf.size - 1
    uv = tf.inverse(j256[:, :2])
    if ref_depth_m is None:
        z_root = j256[0, 2] / top * root_range_mm
        z = np.empty(len(j256))
        z[0] = z_root
        z[1:] = (j256[1:, 2] - top / 2) / (top / 2) * offset_range_mm + z_root
    else:
        z = (j256[:, 2] - top / 2) / (top / 2) * offset_range_mm + ref_depth_m * 1000.0
    z = z / 1000.0
    cam = back_project(uv[:, 0], uv[:, 1], z, fx, fy, cx, cy)
    return cam, uv


def reference_depth(depth_crop_m: np.ndarray, mask_crop: np.ndarray) -> float:
    """Median depth (m) of the dog's valid pixels in a crop: the reference of the relative coding."""
    vals = depth_crop_m[mask_crop & (depth_crop_m > 0)]
    if len(vals) == 0:
        raise InputError("the dog mask holds no valid depth pixels (all zero): check the depth image and the mask")
    return float(np.median(vals))


def depth_input(depth_crop_m: np.ndarray, mask_crop: np.ndarray, coding: str = "relative",
                offset_range_mm: float = OFFSET_RANGE_MM, ref_depth_m=None) -> np.ndarray:
    """(..., S, S) crop depth (m) and mask -> (..., C, S, S) float32 network input.

    "paper": one channel, depth / 8 m (0 where there is no dog or no reading).
    "relative": channel 0 = (depth - reference) / offset range, clipped to +-1, channel 1 = dog mask with a
    valid reading; the reference is `reference_depth` (per crop, over the last two axes).
    `ref_depth_m` (scalar or (...,)): the reference when the caller has it already."""
    d = np.asarray(depth_crop_m, dtype=np.float32)
    valid = np.asarray(mask_crop, bool) & (d > 0)
    if coding == "paper":
        return (np.where(valid, d, 0.0) / (ROOT_RANGE_MM / 1000.0))[..., None, :, :].astype(np.float32)
    if coding != "relative":
        raise ValueError(f"unknown depth coding '{coding}'")
    if ref_depth_m is None:
        flat_d, flat_v = d.reshape(-1, d.shape[-2] * d.shape[-1]), valid.reshape(-1, d.shape[-2] * d.shape[-1])
        ref_depth_m = np.array([np.median(x[v]) if v.any() else 0.0 for x, v in zip(flat_d, flat_v)])
    ref = np.asarray(ref_depth_m, np.float32).reshape(d.shape[:-2] + (1, 1))
    rel = np.clip((d - ref) / (offset_range_mm / 1000.0), -1.0, 1.0)
    return np.stack([np.where(valid, rel, 0.0), valid.astype(np.float32)], -3).astype(np.float32)


def heatmaps(j256: np.ndarray, input_size: int = 256, heatmap_size: int = 64, sigma: float = 1.0,
             mirror_peak: float = 0.5, quantise: bool = False) -> np.ndarray:
    """(..., J, 3) J3D256 -> (..., 3 J, hm, hm) float32 maps, ordered joint-major: [j0_xy, j0_yz, j0_xz, j1_xy, ...]."""
    j256 = np.asarray(j256, dtype=np.float32)
    scale = heatmap_size / input_size
    p = (j256 + 0.5) * scale - 0.5        # pixel centres stay centres
    if quantise:
        p = np.floor(j256 * scale)
    g = np.arange(heatmap_size, dtype=np.float32)
    prof = np.exp(-0.5 * ((g - p[..., None]) / sigma) ** 2)          # (..., J, 3, hm): one profile per axis
    sym = MIRROR != np.arange(NUM_JOINTS)
    planes = []
    for plane in PLANES:
        a, b = PLANE_AXES[plane]
        own = prof[..., :, b, :, None] * prof[..., :, a, None, :]     # rows along b, columns along a
        own[..., sym, :, :] = np.maximum(own[..., sym, :, :], own[..., MIRROR[sym], :, :] * mirror_peak)
        planes.append(own)
    maps = np.stack(planes, -3)                                       # (..., J, 3, hm, hm)
    return maps.reshape(maps.shape[:-4] + (3 * NUM_JOINTS, heatmap_size, heatmap_size))