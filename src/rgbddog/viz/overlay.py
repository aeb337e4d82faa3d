"""The projected skeleton drawn over a depth image (an image, or a video of a sequence), for checking
predictions by eye."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..body.skeleton import JOINT_NAMES, PARENTS
from ..errors import InputError
from ..files import atomic_write

_LEFT, _RIGHT, _MID = (230, 60, 60), (60, 120, 235), (60, 200, 90)


def _side(j: int):
    n = JOINT_NAMES[j]
    return _LEFT if n[0] == "l" and n[1].isupper() else _RIGHT if n[0] == "r" and n[1].isupper() else _MID


def overlay_image(depth_m: np.ndarray, uv: np.ndarray, uv_gt: np.ndarray | None = None):
    """(H, W) depth in metres, (43, 2) pixels (and optionally ground truth, drawn thin white) -> PIL RGB
    image. Dog's left in red, right in blue, midline in green."""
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
    return img


def check_video_path(path) -> None:
    """InputError unless `path` names a video `write_video` can write here (before any long work)."""
    suffix = Path(path).suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise InputError(f"video '{path}': use a .mp4 or .gif file name")
    if suffix == ".mp4":
        try:
            import cv2  # noqa: F401
        except ImportError:
            raise InputError("writing .mp4 needs OpenCV: pip install 'rgbddog[video]' (or use a .gif name)") from None


def write_video(path, frames_rgb, fps: float) -> None:
    """RGB frames (an iterable of (H, W, 3) uint8 arrays or PIL images) -> `path`, atomically: .gif with
    Pillow, .mp4 ('mp4v' codec, frames streamed) with OpenCV, the optional extra `rgbddog[video]`."""
    check_video_path(path)
    path = Path(path)
    frames = (np.asarray(f, dtype=np.uint8) for f in frames_rgb)
    first = next(frames, None)
    if first is None:
        raise InputError(f"video '{path}': no frames to write")
    if path.suffix.lower() == ".gif":
        from PIL import Image
        imgs = [Image.fromarray(f) for f in frames]
        atomic_write(path, lambda fh: Image.fromarray(first).save(
            fh, format="GIF", save_all=True, append_images=imgs, duration=int(round(1000 / fps)), loop=0))
        return
    import cv2
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")       # OpenCV writes to a name, not a file object
    H, W = first.shape[:2]
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (W, H))
    try:
        if not writer.isOpened():
            raise InputError(f"OpenCV cannot write '{path}' on this system; use a .gif name")
        writer.write(np.ascontiguousarray(first[..., ::-1]))          # OpenCV wants BGR
        for f in frames:
            writer.write(np.ascontiguousarray(f[..., ::-1]))
        writer.release()
        os.replace(tmp, path)
    except BaseException:
        writer.release()
        tmp.unlink(missing_ok=True)
        raise
