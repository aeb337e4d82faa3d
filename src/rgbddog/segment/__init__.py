"""Segmentation: which pixels of a depth frame are the dog.

Today one documented fallback for recordings without masks (`floor.mask_from_depth`: floor plane
removed, largest blob kept); given masks always win (`dog_mask`). `ground` fits a recording's floor
and the gravity-aligned frame the BVH and glTF are written in.
"""
from __future__ import annotations

import numpy as np

from ..camera import Intrinsics
from .floor import mask_from_depth


def dog_mask(depth_m: np.ndarray, cam: Intrinsics, mask: np.ndarray | None = None) -> np.ndarray:
    """(H, W) depth in metres and an optional given (H, W) mask -> the (H, W) bool dog mask: the given
    mask when there is one, else `mask_from_depth`. The one place this rule lives."""
    if mask is not None:
        return np.asarray(mask, dtype=bool)
    return mask_from_depth(depth_m, cam.fx, cam.fy, cam.cx, cam.cy)
