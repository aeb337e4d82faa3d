"""The projected skeleton drawn over a depth image (PNG bytes, or a video of a sequence), for checking
predictions by eye."""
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
    buf = io.BytesIO()
    overlay_image(depth_m, uv, uv_gt).save(buf, format="PNG")
    return buf.getvalue()


def overlay_image(depth_m: np.ndarray, uv: np.ndarray, uv_gt: np.ndarray | None = None):
    """As `overlay_png`, the picture as a PIL RGB image."""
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
    from pathlib import Path
    from ..errors import InputError
    suffix = Path(path).suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise InputError(f"video '{path}': use a .mp4 or .gif file name")
    if suffix == ".mp4":
        try:
            import cv2  # noqa: F401
        except ImportError:
            raise InputError("writing .mp4 needs OpenCV: pip install 'rgbddog[video]' (or use a .gif name)") from None


def write_video(path, frames_rgb, fps: float) -> None:
    """RGB frames (each (H, W, 3) uint8 or a PIL image) -> `path`, atomically: .gif with Pillow, .mp4
    ('mp4v' codec) with OpenCV, which is the optional extra `rgbddog[video]`."""
    from pathlib import Path
    from ..errors import InputError
    check_video_path(path)
    path = Path(path)
    frames = [np.asarray(f, dtype=np.uint8) for f in frames_rgb]
    if not frames:
        raise InputError(f"video '{path}': no frames to write")
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        from PIL import Image
        imgs = [Image.fromarray(f) for f in frames]
        imgs[0].save(tmp, save_all=True, append_images=imgs[1:], duration=int(round(1000 / fps)), loop=0)
    else:
        import cv2
        H, W = frames[0].shape[:2]
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (W, H))
        if not writer.isOpened():
            raise InputError(f"OpenCV cannot write '{path}' on this system; use a .gif name")
        for f in frames:
            writer.write(np.ascontiguousarray(f[..., ::-1]))           # OpenCV wants BGR
        writer.release()
    tmp.replace(path)
