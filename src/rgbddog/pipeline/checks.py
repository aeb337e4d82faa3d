"""Plausibility checks on a predicted sequence: the frames a user should not trust, each with its reason.

A check never drops a frame (that is `skipped`); it flags it: `Prediction.flagged` with the reason in
`flag_reasons`, the joints kept. Frames: camera (OpenCV axes, metres); masks (H, W) bool; depth uint16
mm or float m. The thresholds are wide on purpose (a flag means "something is wrong here", not "this
frame is a little worse"); each names the fix where there is one.

- non-finite joints: NaN/inf from the network (broken weights, an empty crop);
- few valid depth pixels under the mask: the dog too close to the sensor (its minimum range), or a
  mask over a hole in the depth;
- the dog's distance outside what depth sensors measure (DEPTH_RANGE_M): depth in another unit;
- truncated: the mask touches the image edge (part of the dog is outside the image), with the number
  of predicted joints outside the image; these frames do not feed the shape estimate;
- bones far from the dog's: the frame's predicted bone lengths against the sequence's dog (the median
  relative difference over the bones above BONE_TOLERANCE);
- the dog's size (sum of its 42 bones) outside DOG_SIZE_M: every frame (depth units again, usually).
"""
from __future__ import annotations

import numpy as np

from ..body.skeleton import bone_lengths
from ..camera import Intrinsics

#: metres in which real depth sensors see a dog (Kinect v2 0.5-4.5 m, Azure Kinect 0.25-5.5 m, RealSense
#: D4xx 0.1-10 m, dogs seen whole from 0.3 m at the closest)
DEPTH_RANGE_M = (0.25, 8.0)
#: the sum of the 42 bone lengths of the presets runs 1.46 m (chihuahua) to 5.19 m (great dane); half the
#: smallest to 1.5 x the largest
DOG_SIZE_M = (0.7, 7.8)
#: a smaller mask is no dog (skipped): a chihuahua 0.2 m long seen 5 m away by a Kinect v2 covers ~100
MIN_MASK_PIXELS = 50
#: fewest dog pixels with depth: this many, and this share of the mask
MIN_VALID_PIXELS, MIN_VALID_SHARE = 150, 0.3
BONE_TOLERANCE = 0.5
EDGE_PX = 2


def depth_reasons(depth_m: np.ndarray, mask: np.ndarray) -> list[str]:
    """One frame's depth (H, W) metres and dog mask (H, W) -> its reasons to be flagged (may be empty)."""
    reasons = []
    area = int(mask.sum())
    z = depth_m[mask]
    z = z[z > 0]
    if len(z) < max(MIN_VALID_PIXELS, MIN_VALID_SHARE * area):
        reasons.append(f"only {len(z)} of {area} dog pixels have depth (too close to the sensor, or a hole)")
    if len(z):
        med = float(np.median(z))
        if not DEPTH_RANGE_M[0] <= med <= DEPTH_RANGE_M[1]:
            reasons.append(f"the dog is {med:.2f} m away, outside the {DEPTH_RANGE_M[0]}-{DEPTH_RANGE_M[1]:.0f} m "
                           "depth sensors measure: are the files in millimetres? (--depth-scale)")
    return reasons


def touches_edge(mask: np.ndarray) -> bool:
    """(H, W) bool -> whether the mask reaches within EDGE_PX of the image border."""
    e = EDGE_PX
    return bool(mask[:e].any() or mask[-e:].any() or mask[:, :e].any() or mask[:, -e:].any())


def joints_outside(uv: np.ndarray, cam: Intrinsics) -> np.ndarray:
    """(..., 43, 2) pixels -> (..., 43) bool: outside the image (or not finite)."""
    u, v = uv[..., 0], uv[..., 1]
    inside = (u >= -0.5) & (u <= cam.width - 0.5) & (v >= -0.5) & (v <= cam.height - 0.5)
    return ~inside


def bone_reason(joints_cam: np.ndarray, dog_bones: np.ndarray) -> str:
    """One frame's joints (43, 3) against the dog's (42,) bone lengths -> a reason, or ""."""
    b = bone_lengths(joints_cam[None])[0]
    rel = np.abs(b - dog_bones) / np.maximum(dog_bones, 1e-4)
    dev = float(np.nanmedian(rel)) if np.isfinite(rel).any() else np.inf
    return f"bones {100 * dev:.0f}% off the dog's (median)" if dev > BONE_TOLERANCE else ""


def size_reason(dog_bones: np.ndarray) -> str:
    """The dog's (42,) bone lengths -> a reason its size is implausible, or ""."""
    total = float(np.sum(dog_bones))
    if DOG_SIZE_M[0] <= total <= DOG_SIZE_M[1]:
        return ""
    return (f"the dog's bones sum to {total:.2f} m, outside any dog's {DOG_SIZE_M[0]}-{DOG_SIZE_M[1]} m: "
            "check the depth units (--depth-scale) and the intrinsics")


def joint_checks(cam: Intrinsics, depth_checks: list, truncated: np.ndarray, joints_cam: np.ndarray,
                 uv: np.ndarray, dog_bones: np.ndarray | None = None) -> list[list[str]]:
    """Per frame its reasons to be flagged. depth_checks: F lists of `depth_reasons` (read with the
    depth); truncated (F,) bool (`touches_edge` of the mask); joints (F, 43, 3) camera m, uv (F, 43, 2);
    dog_bones (42,) or None: the bone and size checks against the sequence's dog."""
    outside = joints_outside(uv, cam).sum(-1)
    size = size_reason(dog_bones) if dog_bones is not None else ""
    out = []
    for k, reasons in enumerate(depth_checks):
        finite = bool(np.isfinite(joints_cam[k]).all())
        r = ([] if finite else ["non-finite joints"]) + list(reasons)
        if truncated[k]:
            r.append(f"truncated: the dog touches the image edge ({int(outside[k])} joints outside the image)")
        if dog_bones is not None and finite:
            r += [x for x in (bone_reason(joints_cam[k], dog_bones), size) if x]
        out.append(r)
    return out
