"""Training of the stacked hourglass on rendered shards (nanoGPT's train.py in spirit: one config,
one explicit loop).

    rgbddog train --data DATASET_DIR --out RUN_DIR [--model cpu_small] [--steps N] [--minutes M]
    torchrun --nproc_per_node 4 -m rgbddog train --data ... --out ...      # several GPUs (DDP)

- Options: `net.config.TrainConfig` (one `rgbddog train` option per field; `TrainConfig.validate`).

- Resumable: RUN_DIR/ckpt.pt (weights, optimiser, step; written atomically every `ckpt_minutes`,
  every `ckpt_steps` steps if set, and at the end) is picked up by a rerun with the same RUN_DIR; the
  batch order and the augmentation are functions of (seed, step), so a resumed run sees what the killed
  one would have. A checkpoint of another `--model` is refused with the model to use.
- One run per RUN_DIR: RUN_DIR/train.lock (pid and host) refuses a second run while the first lives;
  a killed run's lock is taken over.
- Progress on stderr: step, loss, images/s, and the validation PA-MPJPE / PCK every `eval_every`.
- RUN_DIR/log.jsonl: one line per evaluation (step, hours, loss, metrics): accuracy against time.
- Augmentation (batched, torch): scale/shift of the crop, left/right mirroring, depth noise and
  dropped pixels, one random occluding square; with `mask_augment` > 0, first the dog's mask degraded
  as segmenters make them (`degrade_masks`: eroded / dilated, holes, paws near the floor lost, a tail
  tip or lower leg lost, a floor strip added); for a depth_only model instead the reference depth moved,
  walls put behind the dog (`depth_only_augment`) and the crop placed by the box a depth segmenter
  would find (`segmenter_box`).
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from scipy import ndimage
import torch.nn.functional as F

from ..body.skeleton import JOINT_INDEX, LEG_CHAINS, MIRROR, NUM_JOINTS, PARENTS
from ..data.dataset import load_split
from ..data.targets import (ROOT_RANGE_MM, CropTransform, box_crop_transform, depth_input, heatmaps,
                            normalise_joints, reference_depth)
from ..render.noise import KinectV2Noise
from ..segment.segmenter import grow_margin
from ..errors import InputError
from ..files import pid_alive
from ..eval.metrics import metrics_3d
from .infer import fast_bf16, joints_to_camera, predict_joints, resolve_device, zoom_crops
from .config import HourglassConfig, TrainConfig
from .model import (StackedHourglass, load_model, save_model, stacked_coord_l1, stacked_mse,
                    widen_state)


# ---------------------------------------------------------------- data

@dataclass(frozen=True)
class Samples:
    """Network inputs (N, C, S, S) float32 and targets J3D in input pixels (N, 43, 3), plus what
    evaluation needs to go back to camera space."""
    inputs: np.ndarray
    joints_in: np.ndarray
    crop: np.ndarray
    ref_depth: np.ndarray
    intrinsics: np.ndarray
    joints_cam: np.ndarray
    uv: np.ndarray
    R: np.ndarray | None = None            # (N, 3, 3) world -> camera (world y up, floor y = 0); None: unknown
    t: np.ndarray | None = None            # (N, 3) m
    mask_bits: np.ndarray | None = None    # (N, S, S / 8) the renderer's dog mask, np.packbits along rows

    def geometry(self, idx) -> "CropGeometry":
        """What `degrade_masks` needs of samples `idx`, as torch tensors."""
        f = lambda a: None if a is None else torch.as_tensor(np.asarray(a[idx]), dtype=torch.float32)
        S = self.inputs.shape[-1]
        mask = None if self.mask_bits is None else torch.from_numpy(
            np.unpackbits(self.mask_bits[idx], axis=-1, count=S).astype(bool))
        return CropGeometry(f(self.crop), f(self.intrinsics), f(self.ref_depth), f(self.joints_cam), mask,
                            f(self.R), f(self.t))


def prepare(arrays: dict, mcfg: HourglassConfig) -> Samples:
    """Shard arrays (`load_split`) -> inputs and coded targets for this model's depth coding."""
    S = arrays["depth"].shape[-1]
    if S != mcfg.input_size:
        raise InputError(f"dataset crops are {S}x{S} but the model takes {mcfg.input_size}: "
                         "set crop_size in the dataset config to the model's input_size")
    if mcfg.sees_unmasked and "depth_full" not in arrays:    # every reading of the crop in
        raise InputError(f"a {mcfg.input} model needs the crops before the mask cut, which this dataset does not "
                         "keep: generate one with \"keep_unmasked\": true in its config")
    n = len(arrays["depth"])
    ref = np.empty(n)
    inputs = np.empty((n, mcfg.in_channels, S, S), np.float32)
    for k in range(0, n, 2048):             # in chunks: the float copies of 50k crops would be ~10 GB at once
        part = slice(k, min(k + 2048, n))
        depth_m, mask = arrays["depth"][part].astype(np.float32) / 1000.0, arrays["mask"][part]
        ref[part] = [reference_depth(d, m) if (m & (d > 0)).any() else jc for d, m, jc in
                     zip(depth_m, mask, arrays["joints_cam"][part, 0, 2])]
        pairs = [] if mcfg.input == "depth_only" else [(depth_m, mask)]
        if mcfg.sees_unmasked:
            full_m = arrays["depth_full"][part].astype(np.float32) / 1000.0
            pairs.append((full_m, full_m > 0))
        inputs[part] = np.concatenate([depth_input(d, m, mcfg.depth_coding, mcfg.offset_range_mm, ref_depth_m=ref[part])
                                       for d, m in pairs], axis=1)
    joints_in = np.empty((n, 43, 3), np.float32)
    for i in range(n):
        tf = CropTransform(*arrays["crop"][i], S)
        joints_in[i] = normalise_joints(arrays["uv"][i], arrays["joints_cam"][i, :, 2], tf,
                                        offset_range_mm=mcfg.offset_range_mm,
                                        ref_depth_m=ref[i] if mcfg.depth_coding == "relative" else None)
    return Samples(inputs, joints_in, arrays["crop"], ref, arrays["intrinsics"], arrays["joints_cam"], arrays["uv"],
                   arrays.get("R"), arrays.get("t"), np.packbits(arrays["mask"].astype(bool), axis=-1))


def augment(x: torch.Tensor, j: torch.Tensor, gen: torch.Generator):
    """Batched augmentation of inputs (B, C, S, S) and joints in input pixels (B, 43, 3)."""
    B, C, S, _ = x.shape
    u = lambda *shape: torch.rand(*shape, generator=gen)
    # scale / shift of the crop
    scale = 0.85 + 0.3 * u(B)
    shift = (u(B, 2) - 0.5) * 0.16 * S
    x = zoom_crops(x, scale, shift)
    c = (S - 1) / 2.0
    j = j.clone()
    j[..., :2] = (j[..., :2] - c) * scale[:, None, None] + c + shift[:, None, :]
    # mirror: flip the image, reflect x, swap left and right joints
    flip = u(B) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(-1), x)
    jm = j[:, torch.as_tensor(MIRROR)].clone()
    jm[..., 0] = S - 1 - jm[..., 0]
    j = torch.where(flip[:, None, None], jm, j)
    # depth noise on the dog, dropped pixels, and one occluding square (all channels zero = no reading)
    noise = torch.randn(B, 1, S, S, generator=gen) * (0.01 * u(B))[:, None, None, None]
    for d in range(0, C, 2):           # each depth channel where its reading channel (or itself: paper) says
        flag = x[:, min(d + 1, C - 1)][:, None]
        x[:, d:d + 1] = torch.where(flag > 0, x[:, d:d + 1] + noise, x[:, d:d + 1])
    keep = (u(B, 1, S, S) > 0.05 * u(B)[:, None, None, None]).float()
    side = (0.1 + 0.3 * u(B)) * S * (u(B) < 0.5)
    x0, y0 = u(B) * S, u(B) * S
    g = torch.arange(S).float()
    sq = ((g[None, :] >= x0[:, None]) & (g[None, :] < x0[:, None] + side[:, None]))[:, None, :] & \
         ((g[None, :] >= y0[:, None]) & (g[None, :] < y0[:, None] + side[:, None]))[:, :, None]
    x = x * keep * (~sq[:, None]).float()
    return x, j


def _bone_projections(points: torch.Tensor, joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(M, 3) points and the joints (M, 43, 3) of each point's dog, or (43, 3) one dog's (m) -> per point
    and bone (parent -> child segment b, child joint b + 1): the segment parameter of the nearest point on it
    (M, 42), 0 at the parent, 1 at the child, and the distance to it (M, 42) m."""
    a = joints[..., torch.as_tensor(PARENTS[1:]), :]                   # (M, 42, 3) or (42, 3) bone starts
    ab = joints[..., 1:, :] - a
    pa = points[:, None, :] - a
    s = ((pa * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0, 1)
    return s, (pa - s[..., None] * ab).norm(dim=-1)


# ---------------------------------------------------------------- the depth order reversed

FLIP_BLEND_M = 0.02    # flip_depth_order: bones within ~2 cm of a reading's nearest share its depth


def flip_depth_order(x: torch.Tensor, j: torch.Tensor, flip: torch.Tensor, metres_per_px: torch.Tensor,
                     offset_range_mm: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Reverse the coarse depth order of the samples `flip` (B,) bool, keep their silhouettes.

    x (B, C, S, S): relative-coded inputs (`data.targets.depth_input`: depth channels at 0, 2, ... each with
    its reading flag after it); j (B, 43, 3): joints in input pixels, z coded over +-offset_range_mm;
    metres_per_px (B,): the crop's scale (reference depth / (fx * crop a)).

    Each reading is split into its nearest bone's depth there (3D, in metres: the bone's part of the
    surface; the depths of bones about as near, `FLIP_BLEND_M`, blended in) and its offset from it (the
    body's thickness, its fur); the bones' depths are mirrored about the reference, the offsets kept:
    d' = d - 2 (c - ref), so a dog walking away becomes one walking
    towards the camera with the same outline, convex surfaces stay convex. The mirror swaps the dog's
    sides, so left and right joints swap too (the same pose, mirrored, is a dog's pose). Then the inputs
    and the joints are re-centred on the flipped readings' median, as `depth_input` centres a crop.

    Why: with a tail hanging like a brush, an animal seen from behind has the outline of one seen from the
    front; only the depth order (is the head nearer than the hips?) tells them apart, and these samples
    have nothing else to go by (docs/network.md, run 7)."""
    if not bool(flip.any()):
        return x, j
    x, j = x.clone(), j.clone()
    S = x.shape[-1]
    top = S - 1
    half = top / 2
    rng_m = offset_range_mm / 1000.0
    g = torch.arange(S, dtype=torch.float32)
    for b in torch.nonzero(flip)[:, 0].tolist():
        mpp = float(metres_per_px[b])
        # joints in metres: x, y from input pixels, z relative to the reference
        jm = torch.stack([j[b, :, 0] * mpp, j[b, :, 1] * mpp, (j[b, :, 2] - half) / half * rng_m], -1)
        z_start = jm[torch.as_tensor(PARENTS[1:]), 2]                                         # (42,) bone starts
        shift = None
        for d in range(0, x.shape[1], 2):
            valid = x[b, d + 1] > 0
            if not bool(valid.any()):
                continue
            rows, cols = torch.nonzero(valid, as_tuple=True)
            pts = torch.stack([g[cols] * mpp, g[rows] * mpp, x[b, d][valid] * rng_m], -1)      # (M, 3) m
            s, dist = _bone_projections(pts, jm)                                              # (M, 42) each
            # the nearest bones' depths blended (softmin over the distance): no seam where the nearest changes
            w = torch.softmax(-(dist - dist.min(1, keepdim=True).values) / FLIP_BLEND_M, 1)
            bone_z = (w * (z_start + s * (jm[1:, 2] - z_start))).sum(1)                       # c - ref (m)
            flipped = x[b, d][valid] - 2.0 * bone_z / rng_m
            if shift is None:           # the first depth channel's median re-centres all of them
                shift = flipped.median()
            x[b, d][valid] = (flipped - shift).clamp(-1.0, 1.0)
        j[b, :, 2] = top - j[b, :, 2] - (0.0 if shift is None else float(shift) * half)
        j[b] = j[b, torch.as_tensor(MIRROR)]
    return x, j


# ---------------------------------------------------------------- masks as segmenters make them

#: Given that a sample's mask is degraded (probability TrainConfig.mask_augment), the chance of each
#: degradation (several can happen together; erosion and dilation exclude each other). What automatic
#: masks get wrong on small dogs (docs/segmentation.md): the 1-pixel border, paw pixels within sensor
#: noise of the floor, the tail's and thin legs' pixels; RGB masks are often a pixel or two too big.
MASK_DEGRADATIONS = {"erode": 0.4, "dilate": 0.2, "holes": 0.3, "paws_on_floor": 0.5, "part_tip": 0.3,
                     "floor_strip": 0.2}
EDGE_PX = (1.0, 2.0)          # erosion / dilation radius, full-image pixels (a segmenter's ragged border)
HOLE_PX = (1.0, 3.0)          # radius of each of 1-4 holes, full-image pixels (the sensor's dropout blobs are ~3)
FLOOR_MARGINS = (0.5, 2.0)    # paw readings under m x the segmenter's grow margin (segment.segmenter.grow_margin:
                              # 2.5 sigma, at least 1.2 cm) are floor to it; above 1 its growth stopped short
CONTACT_M = 0.05              # dog readings this low are the paws and lower legs that touch the floor
STRIP_PX = (1.0, 3.0)         # floor taken with them: this far (full-image pixels; mixed pixels at the contact)
PART_CAP_M = 0.05             # a pixel belongs to its nearest bone only this close (a great dane's forearm: ~3.5 cm)
MAX_LAYERS = 12               # border layers examined (crop pixels; the crop enlarges a small dog ~3x)
_SENSOR = KinectV2Noise()     # the noise model the shards are rendered with: axial sigma and working range
# the thin parts whose tip a segmenter misses: (first bone that may go, ..., the last), a bone named by its child
# joint; the tail from tail2 -> tail3 out, a leg from the elbow / knee down
_TIPS = (tuple(range(JOINT_INDEX["tail3"], NUM_JOINTS)),) + tuple(
    tuple(chain[-3:]) for pair in LEG_CHAINS for chain in pair)     # wrist/ankle down, each of the 4 legs


@dataclass(frozen=True)
class CropGeometry:
    """Per sample of a batch, what places a crop's pixels in the scene (torch float32):
    crop (B, 3) a, bx, by: input pixel = a * full-image pixel + b (a = input pixels per full-image pixel);
    intrinsics (B, 4) fx fy cx cy; ref_depth (B,) m (the relative coding's reference); joints_cam (B, 43, 3) m;
    mask (B, S, S) bool, the renderer's dog mask (None: unknown, the input's readings stand in for it);
    R (B, 3, 3), t (B, 3): world -> camera, world y up, floor y = 0 (None: unknown; then nothing that needs
    the floor is done: paws on the floor, floor strip, dilation)."""
    crop: torch.Tensor
    intrinsics: torch.Tensor
    ref_depth: torch.Tensor
    joints_cam: torch.Tensor
    mask: torch.Tensor | None = None
    R: torch.Tensor | None = None
    t: torch.Tensor | None = None


def crop_rays(crop: torch.Tensor, intrinsics: torch.Tensor, S: int) -> torch.Tensor:
    """(B, S, S, 3) the ray (x/z, y/z, 1) of each crop pixel (camera axes x right, y down, z forward): the
    full-image pixel the crop samples (nearest, as `data.dataset.crop_depth_and_mask`) read at depth z is the
    point z * ray."""
    g = torch.arange(S, dtype=torch.float32)
    a, bx, by = crop[:, 0:1], crop[:, 1:2], crop[:, 2:3]
    fx, fy, cx, cy = (intrinsics[:, k:k + 1] for k in range(4))
    rx = (torch.round((g - bx) / a) - cx) / fx                       # (B, S) along columns
    ry = (torch.round((g - by) / a) - cy) / fy                       # (B, S) along rows
    B = len(crop)
    return torch.stack([rx[:, None, :].expand(B, S, S), ry[:, :, None].expand(B, S, S), torch.ones(B, S, S)], -1)


def floor_depth(rays: torch.Tensor, R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """(B, S, S) depth (m along z) where each ray meets the floor y = 0; 0 (no reading) where it does not,
    or outside the sensor's working range. The camera-frame "up" is R's second column."""
    up = R[:, :, 1]                                                  # (B, 3)
    up_r = (rays * up[:, None, None, :]).sum(-1)
    z = (up * t).sum(-1)[:, None, None] / torch.where(up_r.abs() > 1e-9, up_r, torch.full_like(up_r, 1e-9))
    return torch.where((z >= _SENSOR.range_min) & (z <= _SENSOR.range_max), z, torch.zeros_like(z))


def height_above_floor(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """(B, ..., 3) camera points (m) -> (B, ...) their height above the floor y = 0 (m)."""
    up = R[:, :, 1]
    shape = (len(up),) + (1,) * (points.dim() - 2) + (3,)
    return ((points - t.reshape(shape)) * up.reshape(shape)).sum(-1)


def border_layers(mask: torch.Tensor, layers: int = MAX_LAYERS) -> torch.Tensor:
    """(B, S, S) bool -> (B, S, S) float: 1 on the mask's border (a pixel with a non-mask pixel among its 8
    neighbours), 2 on the next layer in, ..., layers + 1 deeper; 0 off the mask (chessboard distance to the
    outside; outside the crop does not count as outside the mask). `border_layers(~mask)` is the distance
    of the other pixels to the mask. scipy's chessboard distance transform (the edge-padded crop, so its
    edge is no outside): ~30x faster than repeated 3x3 min-pooling, which gave the same layers."""
    m = mask.cpu().numpy()
    depth = np.zeros(m.shape, np.float32)
    for b in range(len(m)):
        d = ndimage.distance_transform_cdt(np.pad(m[b], 1, mode="edge"), metric="chessboard")[1:-1, 1:-1]
        depth[b] = np.where(d < 0, layers + 1, np.minimum(d, layers + 1))      # -1: no outside at all
    return torch.from_numpy(depth).to(mask.device)


def _within(layer: torch.Tensor, radius: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Pixels of layer 1..radius (radius (B,) in crop pixels, fractional): the last, partial layer is taken
    with probability its fraction (per pixel, u (B, S, S) uniforms), as a radius under one crop pixel (a big
    dog's crop is smaller than its image) takes a fraction of the border."""
    share = (radius.clamp(max=MAX_LAYERS)[:, None, None] - layer + 1).clamp(0, 1)
    return (layer > 0) & (u < share)


def _code(depth_m: torch.Tensor, ref: torch.Tensor, mcfg: HourglassConfig) -> torch.Tensor:
    """Depth (B, S, S) m -> channel 0 of the input (`data.targets.depth_input`)."""
    if mcfg.depth_coding == "relative":
        return ((depth_m - ref[:, None, None]) / (mcfg.offset_range_mm / 1000.0)).clamp(-1.0, 1.0)
    return depth_m / (ROOT_RANGE_MM / 1000.0)


def _decode(x0: torch.Tensor, ref: torch.Tensor, mcfg: HourglassConfig) -> torch.Tensor:
    """Channel 0 of the input -> depth (B, S, S) m (exact where the relative coding did not clip)."""
    if mcfg.depth_coding == "relative":
        return ref[:, None, None] + x0 * (mcfg.offset_range_mm / 1000.0)
    return x0 * (ROOT_RANGE_MM / 1000.0)


def _nearest_bone(points: torch.Tensor, joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(M, 3) points and (M, 43, 3) the joints of each point's dog (m) -> (M,) the child joint of the
    nearest bone (parent -> child segment) and the distance to it (m): a crude part labelling."""
    best_d, k = _bone_projections(points, joints)[1].min(1)
    return k + 1, best_d


def _layers_for(radius: torch.Tensor) -> int:
    """Border layers that radii (crop pixels) reach: no deeper layer can be taken (`_within`)."""
    return int(min(MAX_LAYERS, math.ceil(float(radius.max())))) if len(radius) else 0


def degrade_masks(x: torch.Tensor, j: torch.Tensor, geom: CropGeometry, gen: torch.Generator, p: float,
                  mcfg: HourglassConfig, chances: dict | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Batched: inputs (B, C, S, S) as `data.targets.depth_input` makes them and joints in input pixels
    (B, 43, 3) -> the same with, for each sample with probability `p`, the dog's mask degraded the ways
    segmenters get it wrong (each of `MASK_DEGRADATIONS` with its chance, or with `chances`); new tensors.

    Removed pixels lose their depth (the input is the masked depth); added pixels (dilation, floor strip)
    are floor, whose depth is the floor plane's along the pixel's ray (the shards store the masked depth
    only) plus the sensor's axial noise. Sizes are drawn in full-image pixels and scaled by the crop's a.
    The relative coding's reference (the median depth of the mask's readings) is taken again from the
    degraded mask, as inference would, and the joints' depth coordinate moves with it. A sample left with
    no reading keeps its mask. Every draw is made for every sample, in a fixed order, before anything
    else: the result is a function of the generator's state (and the other samples do not change it)."""
    chances = MASK_DEGRADATIONS if chances is None else {k: chances.get(k, 0.0) for k in MASK_DEGRADATIONS}
    B, C, S, _ = x.shape
    u = lambda *shape: torch.rand(*shape, generator=gen)
    span = lambda lo_hi, *shape: lo_hi[0] + (lo_hi[1] - lo_hi[0]) * u(*shape)
    # ---- the draws
    degrade = u(B) < p
    pick = {k: u(B) < c for k, c in chances.items()}
    pick["dilate"] &= ~pick["erode"]
    edge_px, u_edge = span(EDGE_PX, B), u(B, S, S)
    n_holes = 4
    hole_px = span(HOLE_PX, B, n_holes)
    hole_on = u(B, n_holes) < torch.linspace(1.0, 0.25, n_holes)       # 1 to 4 holes
    hole_at = u(B, n_holes)                                            # which reading each is centred on
    k_margin = span(FLOOR_MARGINS, B)
    leg = 1 + torch.randint(len(_TIPS) - 1, (B,), generator=gen)
    part = torch.where(u(B) < 0.5, torch.zeros_like(leg), leg)         # the tail half the time, else a leg
    first = u(B)                                                       # where along the part the loss starts
    strip_px, u_strip = span(STRIP_PX, B), u(B, S, S)
    floor_noise = torch.randn(B, S, S, generator=gen)
    u_mixed, mix = u(B, S, S), u(B, S, S)
    sel = torch.nonzero(degrade).flatten()
    if len(sel) == 0:
        return x, j

    # ---- the degraded samples only (n of them)
    n = len(sel)
    pick = {k: v[sel] for k, v in pick.items()}
    px = geom.crop[sel, 0]                                             # input pixels per full-image pixel
    xs = x[sel]
    mc = 1 if C > 1 else 0                                             # the mask channel (paper: depth > 0)
    valid = xs[:, mc] > 0                                              # the readings (mask channel, or depth > 0)
    true_mask = geom.mask[sel] if geom.mask is not None else valid
    ref0 = geom.ref_depth[sel]
    depth = _decode(xs[:, 0], ref0, mcfg)
    rays = crop_rays(geom.crop[sel], geom.intrinsics[sel], S)
    points = depth[..., None] * rays
    has_floor = geom.R is not None and geom.t is not None
    if has_floor:
        R, t = geom.R[sel], geom.t[sel]
        height = height_above_floor(points, R, t)
        floor = floor_depth(rays, R, t)
        floor = torch.where(floor > 0, floor + floor_noise[sel] * _axial_sigma(floor), floor)
    removed = torch.zeros(n, S, S, dtype=torch.bool)
    added = torch.zeros(n, S, S, dtype=torch.bool)

    # erosion / dilation of the dog's silhouette (not of its readings: the gaps in them at its own depth
    # edges are no mask's border) by 1-2 full-image pixels
    edge = edge_px[sel] * px
    if pick["erode"].any():
        on = pick["erode"]
        inner = _within(border_layers(true_mask, _layers_for(edge[on])), edge, u_edge[sel])
        removed |= on[:, None, None] & inner & valid
    if has_floor and pick["dilate"].any():
        on = pick["dilate"]
        ring = _within(border_layers(~true_mask, _layers_for(edge[on])), edge, u_edge[sel]) & (floor > 0)
        added |= on[:, None, None] & ring

    # holes: 1-4 discs, each centred on a reading
    count = valid.flatten(1).sum(1)
    order = torch.sort((~valid).flatten(1).to(torch.uint8), dim=1, stable=True).indices   # readings first
    at = (hole_at[sel] * count[:, None]).long().clamp_max((count[:, None] - 1).clamp_min(0))
    centres = order.gather(1, at)
    radius = hole_px[sel] * px[:, None]
    g = torch.arange(S, dtype=torch.float32)
    cy, cx = (centres // S).float(), (centres % S).float()
    d2 = (g[None, None, :, None] - cy[..., None, None]) ** 2 + (g[None, None, None, :] - cx[..., None, None]) ** 2
    holes = ((d2 <= radius[..., None, None] ** 2) & hole_on[sel][..., None, None]).any(1)
    removed |= pick["holes"][:, None, None] & holes & valid

    # paw readings within m grow margins of the floor (what segment.segmenter leaves with the floor)
    if has_floor:
        near_floor = height < k_margin[sel][:, None, None] * torch.from_numpy(grow_margin(depth.numpy())).float()
        removed |= pick["paws_on_floor"][:, None, None] & valid & near_floor

    # the tip of the tail or of one lower leg: the readings whose nearest bone is in it
    tip = torch.zeros(n, NUM_JOINTS, dtype=torch.bool)
    for row, b in enumerate(sel.tolist()):
        chain = _TIPS[int(part[b])]
        tip[row, list(chain[int(first[b] * len(chain)):])] = True
    on_px = pick["part_tip"][:, None, None] & valid
    if on_px.any():
        rows, ii, jj = torch.nonzero(on_px, as_tuple=True)
        bone, dist = _nearest_bone(points[rows, ii, jj], geom.joints_cam[sel][rows])
        lost = tip[rows, bone] & (dist < PART_CAP_M)
        removed[rows[lost], ii[lost], jj[lost]] = True

    # a strip of floor round the readings that touch it
    if has_floor and pick["floor_strip"].any():
        on = pick["floor_strip"]
        strip = strip_px[sel] * px
        contact = valid & (height < CONTACT_M)
        near = _within(border_layers(~contact, _layers_for(strip[on])), strip, u_strip[sel])
        added |= on[:, None, None] & near & ~true_mask & (floor > 0)

    new_valid = (valid & ~removed) | added
    keep = new_valid.flatten(1).any(1) & (removed | added).flatten(1).any(1)   # changed, and not to nothing
    if not keep.any():
        return x, j
    sel, rows = sel[keep], torch.nonzero(keep).flatten()
    new_valid, added = new_valid[rows], added[rows]
    if has_floor:
        # added floor next to a dog reading more than the sensor's jump nearer is, as the renderer makes it
        # (render.noise), a mixed pixel between the two depths with the sensor's probability
        fl, d, v = floor[rows], depth[rows], valid[rows]
        nearest = -F.max_pool2d(-torch.where(v, d, torch.full_like(d, 1e9))[:, None], 3, 1, 1)[:, 0]
        mixed = added & (nearest < fl - _SENSOR.flying_jump) & (u_mixed[sel] < _SENSOR.flying_p)
        m = mix[sel]
        depth = torch.where(added, torch.where(mixed, m * fl + (1 - m) * nearest, fl), d)
    else:
        depth = depth[rows]
    ref = ref0[rows].clone()
    x, j = x.clone(), j.clone()
    if mcfg.depth_coding == "relative":
        for r in range(len(rows)):
            ref[r] = torch.quantile(depth[r][new_valid[r]].double(), 0.5).float()
        j[sel, :, 2] += ((ref0[rows] - ref) / (mcfg.offset_range_mm / 1000.0) * ((S - 1) / 2))[:, None]
    x[sel, 0] = torch.where(new_valid, _code(depth, ref, mcfg), torch.zeros_like(depth))
    if C > 1:
        x[sel, 1] = new_valid.float()
    if C == 4:                     # masked_and_full: every reading's depth is coded from the new reference too
        full, read = x[sel, 2], x[sel, 3] > 0
        moved = (full + ((ref0[rows] - ref) / (mcfg.offset_range_mm / 1000.0))[:, None, None]).clamp(-1, 1)
        x[sel, 2] = torch.where(read & (full.abs() < 1), moved, full)
    return x, j


#: What a segmenter's mask changes in a depth_only input besides the crop's place and size (`augment`'s
#: scale and shift): the reference depth, the median of the mask's readings, by ~1-3 cm (a strip of floor
#: taken, a leg lost)
REF_JITTER_M = 0.03
#: The shards' scenes have a floor, the handler's legs and nothing behind the dog (no reading above the
#: floor's far edge); real rooms have walls and corners there, which a depth_only input sees. With this
#: chance per sample, one or two planes (a wall, a corner) this far behind the dog's farthest reading (m),
#: tilted by up to WALL_TILT m across the crop (less where that would bring them within WALL_CLEAR of it)
WALL_P, WALL_BEHIND_M, WALL_TILT, WALL_CLEAR = 0.5, (0.1, 1.2), 0.6, 0.05


def depth_only_augment(x: torch.Tensor, j: torch.Tensor, dog: torch.Tensor, gen: torch.Generator, p: float,
                       mcfg: HourglassConfig, ref_jitter: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """depth_only inputs (B, 2, S, S), joints in input pixels (B, 43, 3) and the dog's mask in the crop
    (B, S, S) bool -> the same inputs and joints (new tensors) with, for each sample with probability `p`:
    the reference depth moved by N(0, REF_JITTER_M) m (the depth channel and the joints' depth coordinate
    together; readings clipped at +-1 stay clipped); and then, with probability WALL_P, a wall or a corner
    behind the dog (a pixel takes the nearer of its reading and the planes'; the planes stay behind the
    dog, so the dog is not touched). Draws in a fixed order, for every sample. ref_jitter=False: walls
    only (a masked_and_full model's every-reading pair, whose reference `degrade_masks` moves)."""
    B, _, S, _ = x.shape
    u = lambda *shape: torch.rand(*shape, generator=gen)
    r = mcfg.offset_range_mm / 1000.0
    on = u(B) < p
    delta = torch.randn(B, generator=gen) * REF_JITTER_M * on / r * float(ref_jitter)
    wall_on = on & (u(B) < WALL_P)
    corner = u(B) < 0.5
    behind = (WALL_BEHIND_M[0] + (WALL_BEHIND_M[1] - WALL_BEHIND_M[0]) * u(B, 2)) / r
    tilt = (u(B, 2, 2) * 2 - 1) * torch.clamp(behind - WALL_CLEAR / r, max=WALL_TILT / r)[..., None]
    x, j = x.clone(), j.clone()
    readings = x[:, -1] > 0
    shifted = x[:, 0] - delta[:, None, None]
    x[:, 0] = torch.where(readings & (x[:, 0].abs() < 1), shifted.clamp(-1, 1), x[:, 0])
    j[..., 2] -= (delta * ((S - 1) / 2))[:, None]
    if wall_on.any():
        on_dog = dog & readings
        far = torch.where(on_dog, x[:, 0], torch.full_like(x[:, 0], -1.0)).flatten(1).max(1).values   # (B,)
        g = torch.linspace(-0.5, 0.5, S)
        planes = far[:, None, None, None] + behind[:, :, None, None] \
            + tilt[:, :, 0, None, None] * g[None, None, None, :] + tilt[:, :, 1, None, None] * g[None, None, :, None]
        second = torch.where(corner[:, None, None], planes[:, 1], torch.full_like(planes[:, 1], 9.0))
        # coded like the input: a wall more than the coding's range behind reads as +1 (clipped), as a
        # room's far walls do in a real recording, where every pixel above the floor has a reading
        wall = torch.minimum(planes[:, 0], second).clamp(max=1.0)     # (B, S, S)
        seen = wall_on[:, None, None].expand_as(wall)
        nearer = torch.where(readings, torch.minimum(x[:, 0], wall), wall)
        x[:, 0] = torch.where(seen, nearer, x[:, 0])
        x[:, 1] = torch.where(seen, torch.ones_like(x[:, 1]), x[:, 1])
    return x, j


#: Given a sample whose mask is degraded (TrainConfig.mask_augment), the chance that its crop is
#: also placed as a depth segmenter's mask would place it (`segmenter_box`), and how far (full-image pixels)
#: each side of that box may come in beyond the dog's readings: a ragged border, paws within the noise of
#: the floor. Why: the shards' crops come from the renderer's silhouette, unread pixels included; on the
#: clutter scenes a small dog's unread tail moved the automatic box by ~12 of ~100 pixels and cost the
#: depth_only network +9% (docs/network.md, "The crop box as a segmenter places it").
BOX_P, BOX_SHRINK_PX = 0.5, 2.0
#: A box that would zoom the crop in more than this is left alone: most of the dog then has no readings
#: (an occluder, dropout), and a segmenter would have failed on it rather than cropped it
BOX_MAX_ZOOM = 1.35


def segmenter_box(x: torch.Tensor, j: torch.Tensor, dog: torch.Tensor, crop_a: torch.Tensor, gen: torch.Generator,
                  p: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs (B, C, S, S) whose last channel marks the readings, joints in input pixels (B, 43, 3), the dog's
    mask in the crop (B, S, S) bool and the crops' scale a (B,: input pixels per full-image pixel) -> the
    same (new tensors) with, for
    each sample with probability `p` * BOX_P, the crop moved to the box a depth segmenter would find: the
    bounding box of the dog's readings only (a thin tail seen edge-on, the rim of a leg have none), each
    side brought in by U(0, BOX_SHRINK_PX) full-image pixels (not when that zooms in by more than
    BOX_MAX_ZOOM). The input is zoomed and shifted as Algorithm 1
    (`data.targets.box_crop_transform`) crops from that box, the joints with it. Draws in a fixed order,
    for every sample."""
    B, _, S, _ = x.shape
    u = lambda *shape: torch.rand(*shape, generator=gen)
    on = (u(B) < p) & (u(B) < BOX_P)
    shrink = u(B, 4) * BOX_SHRINK_PX * crop_a[:, None]          # crop pixels: x0, x1, y0, y1
    seen = dog & (x[:, -1] > 0)
    rows = [b for b in torch.nonzero(on).flatten().tolist() if seen[b].any()]
    if not rows:
        return x, j
    scale, shift = torch.empty(len(rows)), torch.empty(len(rows), 2)
    c = (S - 1) / 2.0
    for r, b in enumerate(rows):
        ys, xs = torch.nonzero(seen[b], as_tuple=True)
        x0, x1 = float(xs.min()) + float(shrink[b, 0]), float(xs.max()) - float(shrink[b, 1])
        y0, y1 = float(ys.min()) + float(shrink[b, 2]), float(ys.max()) - float(shrink[b, 3])
        if x1 < x0:
            x0 = x1 = 0.5 * (float(xs.min()) + float(xs.max()))
        if y1 < y0:
            y0 = y1 = 0.5 * (float(ys.min()) + float(ys.max()))
        tf = box_crop_transform(x0, x1, y0, y1, S)                   # crop pixel -> new crop pixel
        scale[r] = tf.a
        shift[r, 0], shift[r, 1] = tf.bx + (tf.a - 1) * c, tf.by + (tf.a - 1) * c
    ok = scale <= BOX_MAX_ZOOM
    if not ok.any():
        return x, j
    idx, scale, shift = torch.as_tensor(rows)[ok], scale[ok], shift[ok]
    x, j = x.clone(), j.clone()
    x[idx] = zoom_crops(x[idx], scale, shift)
    j[idx, :, :2] = (j[idx, :, :2] - c) * scale[:, None, None] + c + shift[:, None, :]
    return x, j


def _axial_sigma(depth_m: torch.Tensor) -> torch.Tensor:
    """The sensor's axial noise (m) at depth (m), facing the camera (render.noise.KinectV2Noise.sigma)."""
    return _SENSOR.axial_a + _SENSOR.axial_b * (depth_m - 0.5) ** 2


def target_maps(joints_in: np.ndarray, mcfg: HourglassConfig) -> torch.Tensor:
    return torch.from_numpy(heatmaps(joints_in, mcfg.input_size, mcfg.heatmap_size))


# ---------------------------------------------------------------- evaluation

def validate(model, val: Samples, device) -> dict:
    j_in, _ = predict_joints(model, val.inputs, device=device)
    cam, _ = joints_to_camera(j_in, val.crop, val.ref_depth, val.intrinsics, model.cfg)
    m = metrics_3d(cam, val.joints_cam)
    return {"MPJPE": m["MPJPE"]["All"], "PA-MPJPE": m["PA-MPJPE"]["All"], "PA-PCK3D": m["PA-PCK3D"]["All"]}


# ---------------------------------------------------------------- loop

def _lr(cfg: TrainConfig, step: int) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(t, 1.0))))


def _save_checkpoint(path: Path, model, opt, step: int, cfg: TrainConfig, elapsed_s: float):
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save({"model": model.state_dict(), "optim": opt.state_dict(), "step": step, "elapsed_s": elapsed_s,
                "model_config": asdict(model.cfg), "train_config": asdict(cfg)}, tmp)
    os.replace(tmp, path)


def train(cfg: TrainConfig, log=lambda s: print(s, file=sys.stderr, flush=True)) -> Path:
    """Train (or resume) into cfg.out; returns the path of the final weights (model.safetensors).
    A bad option (`TrainConfig.validate`) raises InputError before anything is written."""
    cfg.validate()
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if world > 1:
        torch.distributed.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    device = resolve_device(cfg.device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    mcfg = HourglassConfig.named(cfg.model)
    out = Path(cfg.out)

    # a second run into the same folder is refused at once (not after loading the data); under torchrun
    # rank 0 holds the lock for all ranks
    lock = _RunLock(out) if rank == 0 else None
    try:
        ck = _read_checkpoint(out / "ckpt.pt", cfg, mcfg)
        train_set, val_set, N = _load_data(cfg, mcfg, rank, log)
        return _train(cfg, mcfg, out, device, world, rank, train_set, val_set, N, log, ck)
    finally:
        if lock is not None:
            lock.release()
        if world > 1:
            torch.distributed.destroy_process_group()


def _read_checkpoint(path: Path, cfg: TrainConfig, mcfg: HourglassConfig) -> dict | None:
    """RUN/ckpt.pt as a dict (None when there is none); a one-line InputError when it does not load, or
    was made with another model config (which is not corruption: the message names the right --model)."""
    if not path.is_file():
        return None
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001
        raise InputError(f"checkpoint '{path}' is corrupt ({type(e).__name__}): delete it to start over") from None
    if not isinstance(ck, dict):
        raise InputError(f"checkpoint '{path}' is corrupt (not a training checkpoint): delete it to start over")
    made_with = ck.get("model_config")
    if isinstance(made_with, dict) and not _same_config(made_with, mcfg):
        name = HourglassConfig.name_of(made_with)
        raise InputError(f"checkpoint in '{path.parent}' was made with model {name or '(a config with no name)'}, "
                         f"not {cfg.model}: " + (f"use --model {name} to resume, " if name else "")
                         + "or a new --out")
    return ck


def _load_data(cfg: TrainConfig, mcfg: HourglassConfig, rank: int, log):
    """The training split of cfg.data, less every k-th shard (validation), prepared for the model."""
    t_load = time.time()
    arrays = load_split(cfg.data, "train", unmasked=mcfg.sees_unmasked)
    if cfg.mask_augment > 0 and "R" not in arrays:       # the floor, for degrade_masks
        arrays |= _camera_poses(cfg.data, arrays["shard"])
        if "R" not in arrays and rank == 0:
            log(f"mask augmentation: no camera poses in '{cfg.data}', so no floor: the paws-on-floor, "
                "floor-strip and dilation degradations are off")
    val_mask = arrays["shard"] % cfg.val_every_kth_shard == 0
    n_shards = len(np.unique(arrays["shard"]))
    if n_shards == 1:                          # k cannot help: a lone shard is always the validation shard
        raise InputError(f"the dataset in '{cfg.data}' has 1 shard with training samples, used for validation: "
                         "generate at least 2 (more dogs, motions, or \"mirror\": true in its config)")
    if val_mask.all() or not val_mask.any():
        raise InputError(f"--val-every-kth-shard {cfg.val_every_kth_shard} leaves {int((~val_mask).sum())} training "
                         f"and {int(val_mask.sum())} validation samples in '{cfg.data}': choose k so both have some")
    val_idx = validation_indices(arrays["shard"], cfg.val_every_kth_shard, cfg.val_samples, cfg.seed)
    val_set = prepare({k: v[val_idx] for k, v in arrays.items()}, mcfg)
    for k in list(arrays):           # one array copied at a time: the peak stays near the data's own size
        arrays[k] = arrays[k][~val_mask]
    train_set = prepare(arrays, mcfg)
    del arrays
    N = len(train_set.inputs)
    if rank == 0:
        log(f"data: {N} training / {len(val_set.inputs)} validation samples ({time.time() - t_load:.0f} s to load)")

    return train_set, val_set, N


def validation_indices(shard: np.ndarray, every_kth: int, samples: int, seed: int) -> np.ndarray:
    """The samples a run validates on: (N,) shard numbers of the training split -> indices of at most
    `samples` of those in every k-th shard, drawn with `seed` (so a model from outside the run,
    benchmarks/bench_val.py, gets the run's own figure)."""
    idx = np.flatnonzero(shard % every_kth == 0)
    return idx[np.random.default_rng(seed).permutation(len(idx))[:samples]]


def _same_config(made_with: dict, mcfg: HourglassConfig) -> bool:
    """A checkpoint's config (asdict) is mcfg's; fields it predates count as their defaults."""
    try:
        return HourglassConfig.from_dict(made_with) == mcfg
    except TypeError:
        return False


def _train(cfg, mcfg, out, device, world, rank, train_set, val_set, N, log, ck) -> Path:
    model = StackedHourglass(mcfg).to(device, memory_format=torch.channels_last)
    use_bf16 = cfg.bf16 and fast_bf16(device)
    if cfg.optimizer == "rmsprop":
        opt = torch.optim.RMSprop(model.parameters(), lr=cfg.lr)
    else:
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    ckpt_path = out / "ckpt.pt"
    step, elapsed = 0, 0.0
    if ck is not None:
        try:
            model.load_state_dict(ck["model"])
            opt.load_state_dict(ck["optim"])
            step, elapsed = int(ck["step"]), float(ck["elapsed_s"])
        except Exception as e:  # noqa: BLE001
            raise InputError(f"checkpoint '{ckpt_path}' is corrupt ({type(e).__name__}): delete it to start over") from None
        if rank == 0:
            log(f"resumed from {ckpt_path} at step {step} ({elapsed / 3600:.2f} h trained)")
    elif cfg.init_from:
        start = load_model(cfg.init_from)
        # the same weights' shapes whatever the input (masked or depth_only: two channels either way); to
        # masked_and_full the two new channels enter with zero weights (widen_state): the same maps at first
        same_layout = replace(start.cfg, features=mcfg.features, input=mcfg.input) == mcfg
        if not same_layout or mcfg.features < start.cfg.features or mcfg.in_channels < start.cfg.in_channels:
            raise InputError(f"--init-from '{cfg.init_from}' is a different model config than '{cfg.model}' "
                             "(only a wider version of the same config, or the same with another input, can "
                             "start from it)")
        # a wider model starts with the same maps (model.widen_state)
        widen = mcfg.features > start.cfg.features or mcfg.in_channels > start.cfg.in_channels
        model.load_state_dict(widen_state(start.state_dict(), model) if widen else start.state_dict())
        if rank == 0:
            log(f"starting from the weights of {cfg.init_from}"
                + (f" (widened {start.cfg.features} -> {mcfg.features} features, {start.cfg.in_channels} -> "
                   f"{mcfg.in_channels} input channels)" if widen else ""))
    ddp_model = model
    if world > 1:
        ddp_model = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device] if "cuda" in device else None)

    t0, last_ckpt, seen, t_rate = time.time(), time.time(), 0, time.time()
    loss_avg = None
    while step < cfg.steps:
        stop = (cfg.minutes and (time.time() - t0) / 60 >= cfg.minutes) or (cfg.stop_at_step and step >= cfg.stop_at_step)
        if world > 1:           # every rank must stop at the same step, or the others hang in all-reduce
            flag = torch.tensor([float(bool(stop))], device=device)
            torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MAX)
            stop = flag.item() > 0
        if stop:
            break
        model.train()
        first = (step * world + rank) * cfg.batch_size
        idx = _batch_indices(first, cfg.batch_size, N, cfg.seed)
        x = torch.from_numpy(train_set.inputs[idx])
        j = torch.from_numpy(train_set.joints_in[idx])
        if cfg.augment or cfg.mask_augment > 0 or cfg.depth_flip > 0:
            gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + step * world + rank)
            if cfg.mask_augment > 0 and mcfg.input == "depth_only":
                geom = train_set.geometry(idx)
                x, j = depth_only_augment(x, j, geom.mask, gen, cfg.mask_augment, mcfg)
                x, j = segmenter_box(x, j, geom.mask, geom.crop[:, 0], gen, cfg.mask_augment)
            elif cfg.mask_augment > 0 and mcfg.input == "masked_and_full":
                # the mask degraded (the masked pair), walls behind (the every-reading pair), and the
                # crop placed by the degraded mask's box, all in the crop the shard's geometry describes
                geom = train_set.geometry(idx)
                x, j = degrade_masks(x, j, geom, gen, cfg.mask_augment, mcfg)
                full, j = depth_only_augment(x[:, 2:], j, geom.mask, gen, cfg.mask_augment, mcfg, ref_jitter=False)
                x = torch.cat([x[:, :2], full], 1)
                x, j = segmenter_box(x, j, x[:, 1] > 0, geom.crop[:, 0], gen, cfg.mask_augment)
            elif cfg.mask_augment > 0:       # first, in the crop the shard's geometry describes
                geom = train_set.geometry(idx)
                x, j = degrade_masks(x, j, geom, gen, cfg.mask_augment, mcfg)
                x, j = _depth_flip(x, j, train_set, idx, gen, cfg, mcfg)    # still in the shard's crop
                x, j = segmenter_box(x, j, x[:, 1] > 0, geom.crop[:, 0], gen, cfg.mask_augment)
            else:
                x, j = _depth_flip(x, j, train_set, idx, gen, cfg, mcfg)
            if cfg.augment:
                x, j = augment(x, j, gen)
        target = target_maps(j.numpy(), mcfg).to(device)
        for group in opt.param_groups:
            group["lr"] = _lr(cfg, step)
        with torch.autocast(device.split(":")[0], dtype=torch.bfloat16, enabled=use_bf16):
            maps = ddp_model(x.to(device, memory_format=torch.channels_last))
        maps = [m.float() for m in maps]
        loss = stacked_mse(maps, target)
        if cfg.coord_weight > 0:
            loss = loss + cfg.coord_weight * stacked_coord_l1(maps, j.to(device), mcfg.input_size)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        seen += cfg.batch_size * world
        loss_avg = loss.item() if loss_avg is None else 0.98 * loss_avg + 0.02 * loss.item()
        if rank != 0:
            continue
        if step % 50 == 0:
            rate = seen / (time.time() - t_rate)
            log(f"step {step}/{cfg.steps}  loss {loss_avg * 1e3:.3f}e-3  {rate:.1f} img/s  lr {_lr(cfg, step):.2e}")
        if step % cfg.eval_every == 0 or step == cfg.steps:
            v = validate(model, val_set, device)
            hours = (elapsed + time.time() - t0) / 3600
            log(f"  val @ {step}: PA-MPJPE {v['PA-MPJPE']:.3f}  MPJPE {v['MPJPE']:.3f}  PA-PCK3D {v['PA-PCK3D']:.3f}"
                f"  ({hours:.2f} h)")
            with open(out / "log.jsonl", "a") as f:
                f.write(json.dumps({"step": step, "hours": round(hours, 4), "loss": loss_avg, **v}) + "\n")
        if time.time() - last_ckpt > cfg.ckpt_minutes * 60 or (cfg.ckpt_steps and step % cfg.ckpt_steps == 0):
            _save_checkpoint(ckpt_path, model, opt, step, cfg, elapsed + time.time() - t0)
            last_ckpt = time.time()
    if rank == 0:
        _save_checkpoint(ckpt_path, model, opt, step, cfg, elapsed + time.time() - t0)
        card = {"steps": step, "train_hours": round((elapsed + time.time() - t0) / 3600, 3),
                "train_samples": N, "train_config": asdict(cfg)}
        save_model(model, out / "model.safetensors", card)
        log(f"saved {out / 'model.safetensors'} at step {step}")
    return out / "model.safetensors"


def _depth_flip(x, j, train_set: Samples, idx, gen, cfg: TrainConfig, mcfg: HourglassConfig):
    """`flip_depth_order` on each sample with probability cfg.depth_flip (no random draw when it is 0, so
    runs without it see the batches they always did); x must still be in the shard's crop (its scale)."""
    if cfg.depth_flip <= 0:
        return x, j
    flip = torch.rand(len(idx), generator=gen) < cfg.depth_flip
    mpp = train_set.ref_depth[idx] / (train_set.intrinsics[idx, 0] * train_set.crop[idx, 0])
    return flip_depth_order(x, j, flip, torch.as_tensor(mpp, dtype=torch.float32), mcfg.offset_range_mm)


class _RunLock:
    """RUN/train.lock: the pid and host of the run training into RUN (O_EXCL). A second run into the same
    folder is refused while that process lives; a dead one's lock (kill -9) is taken over. A lock from
    another host cannot be checked and is refused with the way out (remove it)."""

    def __init__(self, out: Path):
        import socket
        self.path = Path(out) / "train.lock"
        self.made_out = not Path(out).exists()
        Path(out).mkdir(parents=True, exist_ok=True)
        me = f"{os.getpid()} {socket.gethostname()}"
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid, host = self._holder()
                if pid and host and host != socket.gethostname():
                    raise InputError(f"'{self.path}' says a run on {host} (pid {pid}) is training into '{out}': wait "
                                     f"for it, or remove the lock if no such run exists, or choose another --out") from None
                if pid and pid_alive(pid):
                    raise InputError(f"another training run (pid {pid}) is writing '{out}': wait for it, or choose "
                                     "another --out") from None
                self.path.unlink(missing_ok=True)          # stale: its run died
                continue
            with os.fdopen(fd, "w") as f:
                f.write(me)
            return
        raise InputError(f"cannot lock '{out}' ({self.path}): remove it if no training run is writing there")

    def _holder(self) -> tuple[int, str]:
        """(pid, host) in the lock; a lock just created may not hold them yet: read again for a moment."""
        for _ in range(10):
            try:
                pid_s, _, host = self.path.read_text().strip().partition(" ")
                return int(pid_s), host
            except (OSError, ValueError):
                time.sleep(0.1)
        return 0, ""

    def release(self):
        self.path.unlink(missing_ok=True)
        out = self.path.parent
        if self.made_out and out.is_dir() and not any(out.iterdir()):    # nothing written: leave no folder
            out.rmdir()




def _camera_poses(data_dir, shard: np.ndarray) -> dict:
    """R (n, 3, 3) and t (n, 3) of the samples `load_split` returned (it does not return them), from their
    shard numbers `shard` (n,) in its order; {} when a shard lacks them (then no floor is known)."""
    import h5py
    starts = np.flatnonzero(np.r_[True, shard[1:] != shard[:-1]])
    R, t = [], []
    for k, first in enumerate(starts):
        count = (starts[k + 1] if k + 1 < len(starts) else len(shard)) - first
        with h5py.File(Path(data_dir) / f"shard_{int(shard[first]):05d}.h5", "r") as h:
            if "R" not in h or "t" not in h or len(h["R"]) != count:
                return {}
            R.append(h["R"][:])
            t.append(h["t"][:])
    return {"R": np.concatenate(R).astype(np.float32), "t": np.concatenate(t).astype(np.float32)}


def _batch_indices(first: int, batch: int, n: int, seed: int) -> np.ndarray:
    """Samples first..first+batch-1 of the endless stream of seeded per-epoch permutations."""
    out = []
    for i in range(first, first + batch):
        epoch, k = divmod(i, n)
        out.append(_permutation(seed, epoch, n)[k])
    return np.array(out)


_perm_cache: dict = {}


def _permutation(seed: int, epoch: int, n: int) -> np.ndarray:
    key = (seed, epoch, n)
    if key not in _perm_cache:
        _perm_cache.clear()
        _perm_cache[key] = np.random.default_rng([seed, epoch]).permutation(n)
    return _perm_cache[key]
