"""Reading depth recordings: folders as `rgbddog render` writes them, or single depth PNGs.

A folder holds `depth/NNNNNN.png` (16-bit, millimetres, 0 = no reading), optional
`mask/NNNNNN.png` (dog = non-zero) and `intrinsics.json` (width, height, fx, fy, cx, cy).
The frame number of a file is the last group of digits in its name (`000123.png`,
`00_00000123.png` as in the RGBD-Dog dataset). Depth comes back in metres.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..render.camera import Intrinsics, load_camera


@dataclass(frozen=True)
class FrameFile:
    frame: int
    depth: Path
    mask: Path | None


def frame_number(path: Path) -> int:
    digits = re.findall(r"\d+", path.stem)
    if not digits:
        raise InputError(f"'{path.name}': no frame number in the file name (expected e.g. 000123.png)")
    return int(digits[-1])


def read_depth_png(path: Path) -> np.ndarray:
    """16-bit single-channel PNG in millimetres -> (H, W) float64 metres. Refuses 8-bit and colour images,
    which are not depth (a common mix-up with the RGB stream or a normalised preview)."""
    from PIL import Image, UnidentifiedImageError
    try:
        with Image.open(path) as im:
            mode, arr = im.mode, np.asarray(im)
    except (UnidentifiedImageError, OSError) as e:
        raise InputError(f"'{path}' is not a readable image ({e.__class__.__name__})") from None
    if arr.ndim != 2:
        raise InputError(f"'{path}' has {arr.shape[-1]} channels (mode {mode}): depth must be a single-channel "
                         "16-bit PNG in millimetres, not a colour image")
    if arr.dtype != np.uint16 and mode not in ("I;16", "I"):
        raise InputError(f"'{path}' is {arr.dtype} (mode {mode}): depth must be a 16-bit PNG in millimetres; "
                         "an 8-bit image has lost the depth values")
    return arr.astype(np.float64) / 1000.0


def read_mask_png(path: Path, shape: tuple[int, int]) -> np.ndarray:
    from PIL import Image
    try:
        with Image.open(path) as im:
            arr = np.asarray(im)
    except OSError as e:
        raise InputError(f"mask '{path}' is not a readable image ({e.__class__.__name__})") from None
    if arr.ndim == 3:
        arr = arr[..., 0]
    if arr.shape != shape:
        raise InputError(f"mask '{path}' is {arr.shape[1]}x{arr.shape[0]} but its depth image is {shape[1]}x{shape[0]}")
    return arr > 0


def list_frames(input_path: str | Path, intrinsics: str | None = None) -> tuple[Intrinsics, list[FrameFile]]:
    """A recording folder or one depth PNG -> (camera, frames in frame order)."""
    p = Path(input_path)
    if p.is_file():
        if intrinsics is None:
            raise InputError(f"'{p.name}' is a single image: pass --intrinsics FILE (JSON with width, height, "
                             "fx, fy, cx, cy) or a sensor name such as kinect_v2")
        mask = p.parent.parent / "mask" / p.name if p.parent.name == "depth" else None
        return load_camera(intrinsics), [FrameFile(frame_number(p), p, mask if mask and mask.is_file() else None)]
    if not p.is_dir():
        raise InputError(f"input '{p}' not found")
    depth_dir = p / "depth" if (p / "depth").is_dir() else p
    files = sorted(depth_dir.glob("*.png"))
    if not files:
        raise InputError(f"no depth PNGs in '{depth_dir}' (expected {p}/depth/NNNNNN.png)")
    cam_spec = intrinsics or (str(p / "intrinsics.json") if (p / "intrinsics.json").is_file() else None)
    if cam_spec is None:
        raise InputError(f"no intrinsics.json in '{p}': pass --intrinsics FILE or a sensor name (kinect_v2, ...)")
    mask_dir = p / "mask"
    frames = []
    for f in files:
        m = mask_dir / f.name
        frames.append(FrameFile(frame_number(f), f, m if m.is_file() else None))
    frames.sort(key=lambda x: x.frame)
    return load_camera(cam_spec), frames
