"""The recording format, read and written: folders as `rgbddog render` writes them, or single depth PNGs.

A folder holds `depth/NNNNNN.png` (16-bit, millimetres, 0 = no reading), optional
`mask/NNNNNN.png` (dog = non-zero), `intrinsics.json` (width, height, fx, fy, cx, cy, optionally
`fps`, the recording's frame rate, and for rendered recordings the camera pose world -> camera) and,
for rendered recordings, `gt.csv`
(`io.joints_csv`). The frame number of a file is the last group of digits in its name
(`000123.png`, `00_00000123.png` as in the RGBD-Dog dataset). Depth is millimetres in files,
metres in memory.
"""
from __future__ import annotations

import io
import json
import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..camera import Intrinsics, load_camera
from ..errors import InputError
from ..files import atomic_write, atomic_write_text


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


# ---------------------------------------------------------------- reading

def read_depth_mm(path: Path) -> np.ndarray:
    """16-bit single-channel PNG in millimetres -> (H, W) uint16 millimetres. Refuses 8-bit and colour
    images, which are not depth (a common mix-up with the RGB stream or a normalised preview)."""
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
    return arr.astype(np.uint16)


def read_depth_png(path: Path) -> np.ndarray:
    """16-bit depth PNG -> (H, W) float64 metres (`depth_metres` of `read_depth_mm`)."""
    return depth_metres(read_depth_mm(path))


def depth_metres(depth: np.ndarray) -> np.ndarray:
    """One depth frame, integer millimetres or float metres -> float64 metres (non-finite -> 0, no reading)."""
    if np.issubdtype(depth.dtype, np.integer):
        return depth.astype(np.float64) / 1000.0
    d = depth.astype(np.float64)
    return np.where(np.isfinite(d), d, 0.0)


class DepthMetres:
    """A read-only view of (F, H, W) depth frames (mm or m) whose items are `depth_metres` frames,
    converted when asked (a long recording is not copied as float64)."""

    def __init__(self, depth: np.ndarray):
        self.depth = depth

    def __len__(self) -> int:
        return len(self.depth)

    def __getitem__(self, k: int) -> np.ndarray:
        return depth_metres(self.depth[k])


def read_mask_png(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """Mask PNG (dog = non-zero; the first channel of a colour image) -> (H, W) bool, checked against
    its depth image's shape."""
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


def list_frames(input_path: str | Path, intrinsics=None) -> tuple[Intrinsics, list[FrameFile]]:
    """A recording folder or one depth PNG -> (camera, frames in frame order). intrinsics: anything
    `camera.load_camera` takes; default for a folder: its intrinsics.json."""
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
    cam_spec = intrinsics if intrinsics is not None else (
        str(p / "intrinsics.json") if (p / "intrinsics.json").is_file() else None)
    if cam_spec is None:
        raise InputError(f"no intrinsics.json in '{p}': pass --intrinsics FILE or a sensor name (kinect_v2, ...)")
    mask_dir = p / "mask"
    frames = []
    for f in files:
        m = mask_dir / f.name
        frames.append(FrameFile(frame_number(f), f, m if m.is_file() else None))
    frames.sort(key=lambda x: x.frame)
    return load_camera(cam_spec), frames


@dataclass(frozen=True)
class Recording:
    """Depth frames read once. frames (F,) frame numbers; depth_mm (F, H, W) uint16 millimetres
    (0 = no reading); masks (F, H, W) bool, meaningful where has_mask (F,) is set; skipped:
    ((frame, reason), ...) for files that could not be read; fps: frames per second from the folder's
    intrinsics.json (`recording_fps`), None when it has none (or for a single PNG)."""
    cam: Intrinsics
    frames: np.ndarray
    depth_mm: np.ndarray
    masks: np.ndarray
    has_mask: np.ndarray
    skipped: tuple
    fps: float | None = None


def recording_fps(input_path: str | Path) -> float | None:
    """The frame rate (frames per second) of a recording folder: `fps` in its intrinsics.json; None for a
    single PNG, a folder without the file or a file without the key. A bad value is a one-line InputError."""
    path = Path(input_path) / "intrinsics.json"
    if not path.is_file():
        return None
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None                       # list_frames / load_camera report the bad file
    fps = d.get("fps") if isinstance(d, dict) else None
    if fps is None:
        return None
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (math.isfinite(fps) and fps > 0):
        raise InputError(f"'{path}': fps must be a number > 0 (frames per second), got {fps!r}")
    return float(fps)


def read_recording(input_path: str | Path, intrinsics=None, progress=None) -> Recording:
    """A recording folder or one depth PNG (`list_frames`) -> its frames in memory. A frame that cannot
    be read (not a 16-bit PNG, a mask of another size, a size the intrinsics do not have) is skipped
    with its reason; the sequence goes on."""
    cam, files = list_frames(input_path, intrinsics)
    fps = recording_fps(input_path)
    frames, depths, masks, has_mask, skipped = [], [], [], [], []
    for n, f in enumerate(files):
        try:
            d = read_depth_mm(f.depth)
            if d.shape != (cam.height, cam.width):
                raise InputError(f"image is {d.shape[1]}x{d.shape[0]} but the intrinsics say {cam.width}x{cam.height}")
            m = read_mask_png(f.mask, d.shape) if f.mask else None
        except InputError as e:
            skipped.append((f.frame, str(e)))
        else:
            frames.append(f.frame)
            depths.append(d)
            masks.append(np.zeros(d.shape, bool) if m is None else m)
            has_mask.append(m is not None)
        if progress:
            progress(n + 1, len(files))
    shape = (0, cam.height, cam.width)
    return Recording(cam, np.array(frames, dtype=int), np.stack(depths) if depths else np.zeros(shape, np.uint16),
                     np.stack(masks) if masks else np.zeros(shape, bool), np.array(has_mask, dtype=bool), tuple(skipped), fps)


# ---------------------------------------------------------------- writing

def depth_png(depth_m: np.ndarray) -> bytes:
    """Depth in metres -> 16-bit PNG bytes in millimetres (0 stays 0, clipped at 65.535 m)."""
    from PIL import Image
    mm = np.clip(np.round(depth_m * 1000.0), 0, 65535).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(mm).save(buf, format="PNG")
    return buf.getvalue()


def mask_png(mask: np.ndarray) -> bytes:
    """(H, W) bool -> 8-bit PNG bytes, 255 = dog."""
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray((mask.astype(np.uint8) * 255)).save(buf, format="PNG")
    return buf.getvalue()


def write_frame(out_dir: Path, frame: int, depth_m: np.ndarray, mask: np.ndarray) -> None:
    """DIR/depth/NNNNNN.png and DIR/mask/NNNNNN.png of one frame (each atomic)."""
    name = f"{int(frame):06d}.png"
    atomic_write(Path(out_dir) / "depth" / name, lambda fh: fh.write(depth_png(depth_m)))
    atomic_write(Path(out_dir) / "mask" / name, lambda fh: fh.write(mask_png(mask)))


def write_intrinsics(out_dir: Path, cam: Intrinsics, R: np.ndarray | None = None, t: np.ndarray | None = None,
                     fps: float | None = None) -> None:
    """DIR/intrinsics.json: the intrinsics, the frame rate `fps` (frames per second) and the camera pose
    (R (3, 3), t (3,) metres, world -> camera), each when known."""
    d = asdict(cam)
    if fps is not None:
        d["fps"] = float(fps)
    if R is not None:
        d |= {"R_world_to_cam": np.asarray(R).tolist(), "t_world_to_cam": np.asarray(t).tolist()}
    atomic_write_text(Path(out_dir) / "intrinsics.json", json.dumps(d, indent=2) + "\n")
