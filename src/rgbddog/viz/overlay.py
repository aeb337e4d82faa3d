"""The projected skeleton drawn over a depth image (an image, or a video of a sequence), for checking
predictions by eye.

`overlay_image(depth_m, uv)` draws the skeleton over the full depth frame, the frame's own size.
`overlay_panel(depth_m, uv, scores=..., frame=..., text=...)` is what `Prediction.save` writes as
`overlays/NNNNNN.png` (and the video): a header strip (frame number, mean confidence, a left/right
legend) above the full frame, with the crop around the dog outlined in yellow, beside that crop scaled
up to the frame's height. Colours: the dog's left red, right blue, midline (body, neck, head, tail)
green; the ears follow their side. Joint dots grow with confidence (the network's per-joint score,
about 1 = confident, clipped to 0..1); joints under 0.5 are drawn as rings. `text` (e.g. "flagged: ...",
a frame the refinement did not fit) is written in orange on the crop. For an (H, W) frame the panel is
(W + Wc) x (H + Hh) pixels: Wc = H, plus 1 if W + H is odd, and Hh = 24, plus 1 if H is odd, so that
both sizes are even (video codecs want even sizes); 936 x 448 for a Kinect v2 frame (512 x 424).

`contact_sheet(images, columns=4)` tiles images (every k-th overlay panel) into one picture;
`Prediction.save` writes it as `OUT/contact_sheet.png`, beside `overlays/` (not in it, so that
`overlays/*.png` stays one file per frame), whenever it writes overlays: at most 16 frames, evenly
spaced, first frame included.
"""
from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..body.skeleton import JOINT_NAMES, PARENTS
from ..errors import InputError
from ..files import atomic_write

_LEFT, _RIGHT, _MID = (230, 60, 60), (60, 120, 235), (60, 200, 90)
_BOX, _FLAG, _HEADER_BG, _TEXT = (250, 210, 40), (255, 150, 30), (24, 24, 28), (235, 235, 235)
HEADER_H = 24                      # pixels of the header strip above both pictures
LOW_SCORE = 0.5                    # joints under this score are drawn as rings


def _side(j: int):
    n = JOINT_NAMES[j]
    return _LEFT if n[0] == "l" and n[1].isupper() else _RIGHT if n[0] == "r" and n[1].isupper() else _MID


@lru_cache(maxsize=4)
def _font(size: int = 13):
    from PIL import ImageFont
    try:
        return ImageFont.load_default(size=size)       # Pillow >= 10.1 with FreeType
    except TypeError:                                  # older Pillow: the fixed bitmap font
        return ImageFont.load_default()


def _grey(depth_m: np.ndarray) -> np.ndarray:
    """(h, w) metres -> uint8, near bright, far dark (2nd-98th percentile of the readings), 0 = none."""
    valid = depth_m > 0
    grey = np.zeros(depth_m.shape, np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth_m[valid], [2, 98])
        grey[valid] = np.clip(255 - (depth_m[valid] - lo) / max(hi - lo, 1e-6) * 200, 30, 255).astype(np.uint8)
    return grey


def _finite(pts) -> np.ndarray:
    """(J, 2) -> (J,) which rows can be drawn."""
    return np.isfinite(pts).all(axis=1)


def _draw_skeleton(draw, pts, scores=None, width=2, radius=1.5, colour=None):
    """Bones (parent -> child) and joint dots. With scores: dot radius from `radius` (score 0) to
    2.5 * `radius` (score 1), rings under LOW_SCORE. `colour` (one colour, no dots): ground truth."""
    ok = _finite(pts)
    for j, p in enumerate(PARENTS):
        if p >= 0 and ok[p] and ok[j]:
            draw.line([tuple(pts[p]), tuple(pts[j])], fill=colour or _side(j), width=width)
    if colour is not None:
        return
    for j in np.flatnonzero(ok):
        u, v = pts[j]
        s = 1.0 if scores is None else float(np.clip(np.nan_to_num(scores[j]), 0.0, 1.0))
        r = radius * (1.0 + 1.5 * s) if scores is not None else radius
        box = [u - r, v - r, u + r, v + r]
        if s < LOW_SCORE:
            draw.ellipse(box, outline=_side(j), width=max(1, int(round(radius * 0.6))))
        else:
            draw.ellipse(box, fill=_side(j), outline=(255, 255, 255) if scores is not None else None)


def overlay_image(depth_m: np.ndarray, uv: np.ndarray, uv_gt: np.ndarray | None = None,
                  scores: np.ndarray | None = None):
    """(H, W) depth in metres, (43, 2) pixels (and optionally ground truth, drawn thin white) -> PIL RGB
    image of the frame's size. Dog's left in red, right in blue, midline in green; with `scores` (43,)
    the joint dots are sized by confidence."""
    from PIL import Image, ImageDraw
    img = Image.fromarray(_grey(depth_m)).convert("RGB")
    draw = ImageDraw.Draw(img)
    if uv_gt is not None:
        _draw_skeleton(draw, np.asarray(uv_gt, float), width=1, colour=(255, 255, 255))
    _draw_skeleton(draw, np.asarray(uv, float), scores, width=2, radius=1.5)
    return img


def crop_box(uv: np.ndarray, shape, pad: float = 0.2, min_size: int = 32) -> tuple[int, int, int, int]:
    """(43, 2) pixels and the frame's (H, W) -> a square (left, top, right, bottom) pixel box around the
    joints, `pad` of their extent added on each side, at least `min_size` and at most the frame's
    smaller side, moved (not shrunk) to lie inside the frame. No finite joint: the whole frame's
    centre square."""
    H, W = shape[:2]
    pts = np.asarray(uv, float)
    pts = pts[_finite(pts)]
    side_max = min(H, W)
    if len(pts) == 0:
        cu, cv, side = W / 2, H / 2, side_max
    else:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        cu, cv = (lo + hi) / 2
        side = min(max((hi - lo).max() * (1 + 2 * pad), min_size), side_max)
    side = int(round(side))
    left = int(round(np.clip(cu - side / 2, 0, W - side)))
    top = int(round(np.clip(cv - side / 2, 0, H - side)))
    return left, top, left + side, top + side


def frame_label(frame: int | None, scores: np.ndarray | None = None) -> str:
    """The header's text: 'frame 000012  conf 0.87' (the mean of the joints' scores)."""
    parts = [] if frame is None else [f"frame {int(frame):06d}"]
    if scores is not None and np.isfinite(scores).any():
        parts.append(f"conf {float(np.nanmean(scores)):.2f}")
    return "  ".join(parts)


def _header(draw, width: int, height: int, label: str, scored: bool) -> None:
    """The strip above the pictures: the label on the left, the legend on the right."""
    font = _font()
    draw.rectangle([0, 0, width - 1, height - 1], fill=_HEADER_BG)
    y = (height - 14) // 2
    draw.text((6, y), label, fill=_TEXT, font=font)
    items = [("left", _LEFT), ("right", _RIGHT), ("midline", _MID)]
    tail = "dot size = confidence, ring < %.1f" % LOW_SCORE if scored else ""
    x = width - 6 - (draw.textlength(tail, font=font) if tail else 0)
    for name, _ in items:
        x -= 14 + draw.textlength(name, font=font) + 10
    x = max(x, 6 + draw.textlength(label, font=font) + 16)
    for name, colour in items:
        cy = height // 2
        draw.rectangle([x, cy - 4, x + 9, cy + 4], fill=colour)
        draw.text((x + 14, y), name, fill=_TEXT, font=font)
        x += 14 + draw.textlength(name, font=font) + 10
    if tail:
        draw.text((x, y), tail, fill=(170, 170, 170), font=font)


def overlay_panel(depth_m: np.ndarray, uv: np.ndarray, scores: np.ndarray | None = None,
                  frame: int | None = None, text: str | None = None, uv_gt: np.ndarray | None = None):
    """One frame for reading by eye -> PIL RGB image, (W + Wc) x (H + Hh) for an (H, W) frame
    (Wc = H, plus 1 where W + H is odd; Hh = HEADER_H, plus 1 where H is odd): a header strip
    (`frame_label`, legend), the full frame with the crop box in yellow, and the crop (`crop_box` of
    `uv`) scaled up to the frame's height, its depth contrast stretched over the crop. `scores` (43,) size the joint dots; `text` is written on the crop
    (orange), e.g. why the frame is flagged; `uv_gt` is drawn thin white."""
    from PIL import Image, ImageDraw
    depth_m = np.asarray(depth_m, float)
    H, W = depth_m.shape
    uv = np.asarray(uv, float)
    gt = None if uv_gt is None else np.asarray(uv_gt, float)
    Wc, Hh = H + (W + H) % 2, HEADER_H + H % 2
    canvas = Image.new("RGB", (W + Wc, H + Hh), (0, 0, 0))
    draw = ImageDraw.Draw(canvas)
    _header(draw, W + Wc, Hh, frame_label(frame, scores), scores is not None)

    full = overlay_image(depth_m, uv, gt, scores)
    box = crop_box(uv, (H, W))
    ImageDraw.Draw(full).rectangle([box[0], box[1], box[2] - 1, box[3] - 1], outline=_BOX, width=1)
    canvas.paste(full, (0, Hh))

    l, t, r, b = box
    scale = H / (b - t)
    crop = Image.fromarray(_grey(depth_m[t:b, l:r])).convert("RGB").resize((H, H), Image.BILINEAR)
    cdraw = ImageDraw.Draw(crop)
    to_crop = lambda p: (p - np.array([l, t], float) + 0.5) * scale - 0.5   # pixel centres
    width = max(2, int(round(scale * 0.6)))
    if gt is not None:
        _draw_skeleton(cdraw, to_crop(gt), width=max(1, width // 2), colour=(255, 255, 255))
    _draw_skeleton(cdraw, to_crop(uv), scores, width=width, radius=max(2.0, scale * 0.8))
    if text:
        font = _font()
        tb = cdraw.textbbox((6, 6), text, font=font)
        cdraw.rectangle([tb[0] - 3, tb[1] - 3, tb[2] + 3, tb[3] + 3], fill=(0, 0, 0))
        cdraw.text((6, 6), text, fill=_FLAG, font=font)
    canvas.paste(crop, (W, Hh))
    draw.line([(W, Hh), (W, H + Hh - 1)], fill=(90, 90, 90), width=1)
    return canvas


def contact_sheet(images, columns: int = 4, thumb_width: int = 320, gap: int = 4, labels=None):
    """PIL images (or (H, W, 3) uint8 arrays) -> one PIL RGB image: each scaled to `thumb_width` wide
    (height by the first image's aspect), in rows of `columns`, `gap` pixels of black around each, with
    its label (e.g. the frame number; optional, one per image) written at its lower left, readable at
    the thumbnail's size. Size: (c * thumb_width + (c + 1) * gap) x (rows * th + (rows + 1) * gap),
    c = min(columns, n)."""
    from PIL import Image, ImageDraw
    imgs = [im if isinstance(im, Image.Image) else Image.fromarray(np.asarray(im, np.uint8)) for im in images]
    if not imgs:
        raise ValueError("contact_sheet: no images")
    if columns < 1 or thumb_width < 1 or gap < 0:
        raise ValueError("contact_sheet: columns and thumb_width must be >= 1, gap >= 0")
    w0, h0 = imgs[0].size
    th = max(1, int(round(h0 * thumb_width / w0)))
    cols = min(columns, len(imgs))
    rows = -(-len(imgs) // cols)
    sheet = Image.new("RGB", (cols * thumb_width + (cols + 1) * gap, rows * th + (rows + 1) * gap), (0, 0, 0))
    for i, im in enumerate(imgs):
        r, c = divmod(i, cols)
        x, y = gap + c * (thumb_width + gap), gap + r * (th + gap)
        sheet.paste(im.convert("RGB").resize((thumb_width, th), Image.BILINEAR), (x, y))
        if labels is not None and str(labels[i]):
            draw = ImageDraw.Draw(sheet)
            tb = draw.textbbox((x + 4, y + th - 18), str(labels[i]), font=_font())
            draw.rectangle([tb[0] - 2, tb[1] - 2, tb[2] + 2, tb[3] + 2], fill=_HEADER_BG)
            draw.text((x + 4, y + th - 18), str(labels[i]), fill=_TEXT, font=_font())
    return sheet


def sheet_frames(n: int, most: int = 16) -> list[int]:
    """Indices 0..n-1 of the frames a contact sheet shows: every k-th, k = ceil(n / most)."""
    k = max(1, -(-n // most))
    return list(range(0, n, k))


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
        imgs = (Image.fromarray(f) for f in frames)     # Pillow still keeps each frame (palette) to the end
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
