"""The projected skeleton drawn over a depth image (PNG bytes), for checking predictions by eye."""
from __future__ import annotations

import io

import numpy as np

from ..body.skeleton import JOINT_NAMES, PARENTS

_LEFT, _RIGHT, _MID = (230, 60, 60), (60, 120, 235), (60, 200, 90)


def _side(j: int):
    n = JOINT_NAMES[j]
    return _LEFT if n[0] == "l" and n[1].isupper() else _RIGHT if n[0] == "r" and n[1].isupper() else _MID


def overlay_png(depth_m: np.ndarray, uv: np.ndarray, uv_gt: np.ndarray | None = None) -> bytes:
    """(H, W) depth in metres, (43, 2) pixels (and optionally ground truth, drawn thin white) -> PNG bytes.
    Dog's left in red, right in blue, midline in green."""
    from PIL import Image, ImageDraw
    valid = depth_m > 0
    grey = np.zeros(depth_m.shape, np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth_m[valid], [2, 98])
        grey[valid] = np.clip(255 - (depth_m[valid] - lo) / max(hi - lo, 1e-6) * 200, 30, 255).astype(np.uint8)
    img = Image.fromarray(grey).convert("RGB")
    draw = ImageDraw.Draw(img)
    for pts, width, colour in ((uv_gt, 1, (255, 255, 255)), (uv, 2, None)):
        if pts is None:
            continue
        for j, p in enumerate(PARENTS):
            if p >= 0:
                draw.line([tuple(pts[p]), tuple(pts[j])], fill=colour or _side(j), width=width)
        if colour is None:
            for j in range(len(pts)):
                u, v = pts[j]
                draw.ellipse([u - 1.5, v - 1.5, u + 1.5, v + 1.5], fill=_side(j))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
