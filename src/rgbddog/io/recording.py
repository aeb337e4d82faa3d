"""The recording format, read and written: folders as `rgbddog render` writes them, or single depth files;
`open_recording` also opens Azure Kinect .mkv and RealSense .bag files (`io.sensors`).

A folder holds `depth/NNNNNN.png` (16-bit, millimetres, 0 = no reading; also 16-bit/float TIFF and
.npy frames), optional `mask/NNNNNN.png` (dog = non-zero), `intrinsics.json` (width, height, fx, fy,
cx, cy, optionally `fps`, the recording's frame rate, and for rendered recordings the camera pose
world -> camera; or any camera file `camera.load_camera_model` reads) and, for rendered recordings,
`gt.csv` (`io.joints_csv`); for RGB masks, `color/NNNNNN.png|jpg` (the colour image of each frame) and
`color_camera.json` (`camera.load_color_camera`; docs/rgb_masks.md). The frame number of a file is the
last group of digits in its name (`000123.png`, `00_00000123.png` as in the RGBD-Dog dataset). Depth is uint16 millimetres as read
(`sensors.depth_to_mm`), metres in the pipeline. Formats and options: docs/recordings.md.
"""
from __future__ import annotations

import io
import json
import math
import re
import struct
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..camera import Intrinsics, load_camera_model, load_color_camera
from ..errors import InputError
from ..files import atomic_write, atomic_write_text
from .sensors import BagSource, Frame, FrameSource, MkvSource, check_depth_scale, depth_to_mm  # noqa: F401


@dataclass(frozen=True)
class FrameFile:
    frame: int
    depth: Path
    mask: Path | None
    color: Path | None = None


def frame_number(path: Path) -> int:
    digits = re.findall(r"\d+", path.stem)
    if not digits:
        raise InputError(f"'{path.name}': no frame number in the file name (expected e.g. 000123.png)")
    return int(digits[-1])


# ---------------------------------------------------------------- reading

#: depth file types of a recording folder (16-bit PNG, TIFF of integers or float metres, NumPy .npy)
DEPTH_SUFFIXES = (".png", ".tif", ".tiff", ".npy")
#: the PIL exceptions of an unreadable, truncated or oversized image
_IMAGE_ERRORS = (OSError, SyntaxError, ValueError, EOFError, IndexError, TypeError, struct.error)


def _image_errors():
    from PIL import Image
    return _IMAGE_ERRORS + (Image.DecompressionBombError,)


def read_depth_file(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """One depth file (16-bit PNG, TIFF: 16-bit or wider integers, or float metres; .npy: (H, W) integers
    or floats, read with allow_pickle=False) -> the (H, W) array as stored (`sensors.depth_to_mm` makes it
    millimetres). size (W, H): the size the file must have, checked from the header before the pixels are
    decoded, so an image claiming 30000x30000 is refused without decoding it. Refuses colour and 8-bit
    images, which are not depth (a common mix-up with the RGB stream or a normalised preview)."""
    path = Path(path)
    if path.suffix.lower() == ".npy":
        return _read_npy(path, size)
    from PIL import Image, UnidentifiedImageError
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)   # the size is checked below
            with Image.open(path) as im:
                mode, (w, h) = im.mode, im.size
                if size is not None and (w, h) != tuple(size):
                    raise InputError(f"image is {w}x{h} but the intrinsics say {size[0]}x{size[1]}")
                arr = np.asarray(im)
    except InputError:
        raise
    except UnidentifiedImageError:
        raise InputError(f"'{path}' is not a readable image (UnidentifiedImageError)") from None
    except Image.DecompressionBombError:
        raise InputError(f"'{path}' claims more pixels than any depth camera has (DecompressionBombError): "
                         "a corrupt or hostile file") from None
    except _IMAGE_ERRORS as e:
        raise InputError(f"'{path}' is not a readable image ({e.__class__.__name__}: truncated or corrupt?)") from None
    if arr.ndim != 2:
        raise InputError(f"'{path}' has {arr.shape[-1] if arr.ndim == 3 else arr.ndim} channels (mode {mode}): depth "
                         "must be a single-channel 16-bit PNG in millimetres, not a colour image")
    if arr.dtype.itemsize < 2 or arr.dtype == bool:
        raise InputError(f"'{path}' is {arr.dtype} (mode {mode}): depth must be a 16-bit PNG in millimetres; "
                         "an 8-bit image has lost the depth values")
    return arr


def _read_npy(path: Path, size: tuple[int, int] | None) -> np.ndarray:
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)      # the header only, until sliced
    except (ValueError, OSError, EOFError) as e:
        raise InputError(f"'{path}' is not a readable .npy array ({e.__class__.__name__}: "
                         f"{str(e).splitlines()[0][:100]})") from None
    if not isinstance(arr, np.ndarray):
        raise InputError(f"'{path}' holds several arrays: a depth .npy holds one (H, W) array")
    if arr.ndim == 3 and arr.shape[-1] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2:
        raise InputError(f"'{path}' is an array of shape {arr.shape}: a depth frame is one (H, W) array")
    if size is not None and arr.shape != (size[1], size[0]):
        raise InputError(f"image is {arr.shape[1]}x{arr.shape[0]} but the intrinsics say {size[0]}x{size[1]}")
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)) or arr.dtype.itemsize < 2:
        raise InputError(f"'{path}' is {arr.dtype}: depth must be 16-bit or wider integers, or floats in metres")
    return np.array(arr)


def read_depth_mm(path: Path, depth_scale: float | None = None) -> np.ndarray:
    """A depth file (`read_depth_file`: 16-bit PNG in millimetres, TIFF, .npy) -> (H, W) uint16
    millimetres (`sensors.depth_to_mm`; depth_scale metres per unit, default 0.001 for integers and
    1.0 for floats)."""
    return depth_to_mm(read_depth_file(path), depth_scale)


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
    its depth image's shape (from the header, before decoding)."""
    from PIL import Image
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                if im.size != (shape[1], shape[0]):
                    raise InputError(f"mask '{path}' is {im.size[0]}x{im.size[1]} but its depth image is "
                                     f"{shape[1]}x{shape[0]}")
                arr = np.asarray(im)
    except InputError:
        raise
    except _image_errors() as e:
        raise InputError(f"mask '{path}' is not a readable image ({e.__class__.__name__})") from None
    if arr.ndim == 3:
        arr = arr[..., 0]
    if arr.shape != shape:
        raise InputError(f"mask '{path}' is {arr.shape[1]}x{arr.shape[0]} but its depth image is {shape[1]}x{shape[0]}")
    return arr > 0


#: colour image types of a recording folder's color/ (8-bit RGB, RGBA or grey)
COLOR_SUFFIXES = (".png", ".jpg", ".jpeg")
#: the file a recording folder's colour camera is read from (`camera.load_color_camera`)
COLOR_CAMERA_FILE = "color_camera.json"


def read_color_file(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """One colour image (8-bit PNG or JPEG: RGB, RGBA, grey, palette) -> (H, W, 3) uint8 RGB. size (W, H): the
    size it must have, checked from the header before decoding (PIL's decompression-bomb guard applies)."""
    from PIL import Image
    try:
        with Image.open(path) as im:
            if size is not None and im.size != tuple(size):
                raise InputError(f"colour image '{path.name}' is {im.size[0]}x{im.size[1]} but the colour camera "
                                 f"is {size[0]}x{size[1]}")
            if im.mode not in ("RGB", "RGBA", "L", "P", "LA", "CMYK", "YCbCr"):
                raise InputError(f"colour image '{path.name}' is mode {im.mode}: colour images must be 8-bit")
            return np.asarray(im.convert("RGB"))
    except InputError:
        raise
    except _image_errors() as e:
        raise InputError(f"colour image '{path}' is not a readable image ({e.__class__.__name__})") from None


def _color_files(color_dir: Path, camera: str | None) -> dict[int, Path]:
    """color/ -> {frame number: file}; two files of one frame number are a one-line InputError."""
    out: dict[int, Path] = {}
    if not color_dir.is_dir():
        return out
    for f in sorted(color_dir.iterdir()):
        if f.suffix.lower() not in COLOR_SUFFIXES or not f.is_file() or f.name.startswith("."):
            continue
        if camera is not None and not f.name.startswith(camera):
            continue
        k = frame_number(f)
        if k in out:
            raise InputError(f"'{out[k].name}' and '{f.name}' are both frame {k} in '{color_dir}': keep one colour "
                             "file per frame (or pass --camera PREFIX)")
        out[k] = f
    return out


def _mask_for(mask_dir: Path, depth: Path) -> Path | None:
    """The mask of a depth file: mask/ the same name, else mask/ the same stem .png."""
    for m in (mask_dir / depth.name, mask_dir / (depth.stem + ".png")):
        if m.is_file():
            return m
    return None


def camera_prefix(path: Path) -> str:
    """The part of a frame file's name before its frame number ('cam0_000012.png' -> 'cam0')."""
    digits = list(re.finditer(r"\d+", path.stem))
    return path.stem[:digits[-1].start()].rstrip("_-. ") if digits else path.stem


def _depth_files(depth_dir: Path, camera: str | None) -> list[Path]:
    files = sorted(f for f in depth_dir.iterdir() if f.suffix.lower() in DEPTH_SUFFIXES and f.is_file()
                   and not f.name.startswith("."))
    if camera is not None:
        picked = [f for f in files if f.name.startswith(camera)]
        if files and not picked:
            prefixes = sorted({camera_prefix(f) for f in files})
            raise InputError(f"no depth files in '{depth_dir}' start with '{camera}': the cameras there are "
                             f"{', '.join(repr(p) for p in prefixes[:8])}; pass one of them as --camera")
        files = picked
    return files


def list_frames(input_path: str | Path, intrinsics=None, camera: str | None = None) -> tuple[Intrinsics, list[FrameFile]]:
    """A recording folder or one depth file -> (camera, frames in frame order). intrinsics: anything
    `camera.load_camera` takes; default for a folder: its intrinsics.json. camera: keep only the files
    whose name starts with this prefix (several cameras' frames in one folder). Two files of one frame
    number are a one-line InputError naming both and the fix (--camera)."""
    cam, _, frames = _list_frames(Path(input_path), intrinsics, camera)
    return cam, frames


def _peek_size(path: Path) -> tuple[int, int] | None:
    """(W, H) of a depth file from its header, or None (an Azure calibration's mode is picked by it)."""
    try:
        if path.suffix.lower() == ".npy":
            a = np.load(path, mmap_mode="r", allow_pickle=False)
            return (a.shape[1], a.shape[0]) if a.ndim >= 2 else None
        from PIL import Image
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(path) as im:
                return im.size
    except Exception:                                   # unreadable: the frame is skipped with its reason later
        return None


def _list_frames(p: Path, intrinsics, camera):
    if p.is_file():
        if intrinsics is None:
            raise InputError(f"'{p.name}' is a single image: pass --intrinsics FILE (JSON with width, height, "
                             "fx, fy, cx, cy) or a sensor name such as kinect_v2")
        mask = _mask_for(p.parent.parent / "mask", p) if p.parent.name == "depth" else None
        cam, dist = load_camera_model(intrinsics, _peek_size(p))
        return cam, dist, [FrameFile(frame_number(p), p, mask)]
    if not p.is_dir():
        raise InputError(f"input '{p}' not found")
    depth_dir = p / "depth" if (p / "depth").is_dir() else p
    files = _depth_files(depth_dir, camera)
    if not files:
        raise InputError(f"no depth files in '{depth_dir}' (expected {p}/depth/NNNNNN.png, .tif or .npy)")
    cam_spec = intrinsics if intrinsics is not None else (
        str(p / "intrinsics.json") if (p / "intrinsics.json").is_file() else None)
    if cam_spec is None:
        raise InputError(f"no intrinsics.json in '{p}': pass --intrinsics FILE or a sensor name (kinect_v2, ...)")
    mask_dir = p / "mask"
    frames = sorted((FrameFile(frame_number(f), f, _mask_for(mask_dir, f)) for f in files), key=lambda x: x.frame)
    for a, b in zip(frames, frames[1:]):
        if a.frame == b.frame:
            pa, pb = camera_prefix(a.depth), camera_prefix(b.depth)
            fix = (f"pass --camera {pa!r} (or {pb!r}) to read one camera's files" if pa != pb else
                   "keep one file per frame number (e.g. only .png or only .npy)")
            raise InputError(f"'{a.depth.name}' and '{b.depth.name}' are both frame {a.frame} in '{depth_dir}': {fix}")
    cam, dist = load_camera_model(cam_spec, _peek_size(frames[0].depth))
    return cam, dist, frames


class FolderSource(FrameSource):
    """A recording folder (`list_frames`) or one depth file as a FrameSource. Units: depth_scale, else
    millimetres for integer files and metres for float files, checked for a plausible median depth
    (`sensors.check_depth_units`) since the files do not say. Lens distortion: the camera file's, if any.
    fps: the folder's intrinsics.json (`recording_fps`). color: also read color/NNNNNN.png|jpg (by frame
    number; a frame without one has color None) with the colour camera color_camera, else the folder's
    color_camera.json, else its intrinsics.json when that is an Azure Kinect calibration.json."""

    def __init__(self, path: Path, intrinsics=None, depth_scale: float | None = None, camera: str | None = None,
                 color: bool = False, color_camera=None):
        cam, dist, self.files = _list_frames(Path(path), intrinsics, camera)
        cc = self._color_setup(Path(path), camera, color_camera) if color else None
        super().__init__(path, cam, dist, recording_fps(path), len(self.files), depth_scale,
                         check_units=depth_scale is None, color_camera=cc)

    def _color_setup(self, p: Path, camera: str | None, color_camera):
        """Pairs each frame with its colour file -> the colour camera."""
        root = p if p.is_dir() else (p.parent.parent if p.parent.name == "depth" else p.parent)
        color_dir = root / "color"
        colors = _color_files(color_dir, camera)
        if not colors:
            raise InputError(f"no colour images in '{color_dir}' (expected {color_dir}/NNNNNN.png or .jpg beside "
                             "depth/): RGB masks need the colour stream")
        self.files = [FrameFile(f.frame, f.depth, f.mask, colors.get(f.frame)) for f in self.files]
        spec = color_camera
        if spec is None and (root / COLOR_CAMERA_FILE).is_file():
            spec = root / COLOR_CAMERA_FILE
        if spec is None and (root / "intrinsics.json").is_file() and \
                "CalibrationInformation" in (root / "intrinsics.json").read_text(errors="replace"):
            spec = root / "intrinsics.json"
        if spec is None:
            raise InputError(f"no colour camera for '{color_dir}': write {root / COLOR_CAMERA_FILE} (intrinsics with "
                             "R_depth_to_color, t_depth_to_color) or pass --color-camera FILE")
        first = next(iter(colors.values()))
        size = _peek_size(first)
        return load_color_camera(spec if not isinstance(spec, Path) else str(spec), size)

    def _items(self):
        size = (self.cam.width, self.cam.height)
        csize = None if self.color_camera is None else (self.color_camera.cam.width, self.color_camera.cam.height)
        for f in self.files:
            yield f.frame, None, (lambda f=f: self._read(f, size, csize))

    @staticmethod
    def _read(f: FrameFile, size, color_size=None):
        d = read_depth_file(f.depth, size)
        mask = read_mask_png(f.mask, d.shape) if f.mask else None
        if color_size is None:
            return d, mask
        return d, mask, (read_color_file(f.color, color_size) if f.color else None)


def open_recording(path: str | Path, intrinsics=None, depth_scale: float | None = None,
                   camera: str | None = None, color: bool = False, color_camera=None) -> FrameSource:
    """A recording -> a FrameSource that reads its frames one at a time: a folder (DIR/depth/*.png|tif|npy,
    DIR/mask/, DIR/intrinsics.json, or a flat folder of depth files), one depth file, an Azure Kinect .mkv
    or a RealSense .bag (those two need pip install 'rgbddog[sensors]'). intrinsics: a camera for
    `camera.load_camera_model`, overriding the recording's own; depth_scale: metres per depth unit in the
    files (default: the format's, millimetres for integer images); camera: for a folder, the file-name
    prefix of one camera's frames ('cam0'); for a .bag, text in the depth topic's name. docs/recordings.md.
    color: also read each frame's colour image (`Frame.color`) and the colour camera (`src.color_camera`)
    that registers it to the depth; color_camera: a colour camera file (`camera.load_color_camera`)
    overriding the recording's own. docs/rgb_masks.md."""
    p = Path(path)
    scale = check_depth_scale(depth_scale)
    suffix = p.suffix.lower()
    if color_camera is not None and not color:
        raise InputError("a colour camera was given without colour: it is used with an RGB model (--rgb-model)")
    if p.is_file() and suffix == ".mkv":
        return MkvSource(p, intrinsics, scale, color, color_camera)
    if p.is_file() and suffix == ".bag":
        return BagSource(p, intrinsics, scale, camera, color, color_camera)
    return FolderSource(p, intrinsics, scale, camera, color, color_camera)


@dataclass(frozen=True)
class Recording:
    """Depth frames read once. frames (F,) frame numbers; depth_mm (F, H, W) uint16 millimetres
    (0 = no reading); masks (F, H, W) bool, meaningful where has_mask (F,) is set; skipped:
    ((frame, reason), ...) for files that could not be read; fps: frames per second from the folder's
    intrinsics.json (`recording_fps`) or the sensor file, None when it has none (or for a single PNG);
    timestamps (F,) seconds where the format stores them (MKV, .bag), else None."""
    cam: Intrinsics
    frames: np.ndarray
    depth_mm: np.ndarray
    masks: np.ndarray
    has_mask: np.ndarray
    skipped: tuple
    fps: float | None = None
    timestamps: np.ndarray | None = None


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


def read_recording(input_path: str | Path, intrinsics=None, progress=None, *, depth_scale: float | None = None,
                   camera: str | None = None) -> Recording:
    """A recording (`open_recording`: folder, depth file, .mkv, .bag) -> all its frames in memory. A frame
    that cannot be read (not a 16-bit image, a mask of another size, a size the intrinsics do not have,
    a corrupt file) is skipped with its reason; the sequence goes on. progress(done, total) after each
    frame (total: the frames so far where the length is unknown)."""
    src = open_recording(input_path, intrinsics, depth_scale, camera)
    cam = src.cam
    frames, depths, masks, has_mask, stamps = [], [], [], [], []
    for f in src:
        frames.append(f.frame)
        depths.append(f.depth_mm)
        masks.append(np.zeros(f.depth_mm.shape, bool) if f.mask is None else f.mask)
        has_mask.append(f.mask is not None)
        stamps.append(np.nan if f.timestamp is None else f.timestamp)
        if progress:
            done = len(frames) + len(src.skipped)
            progress(done, src.length if src.length is not None else done)
    if progress and src.length is not None and not frames:
        progress(len(src.skipped), src.length)
    shape = (0, cam.height, cam.width)
    ts = np.array(stamps, dtype=np.float64)
    return Recording(cam, np.array(frames, dtype=int), np.stack(depths) if depths else np.zeros(shape, np.uint16),
                     np.stack(masks) if masks else np.zeros(shape, bool), np.array(has_mask, dtype=bool),
                     tuple(src.skipped), src.fps, ts if len(ts) and np.isfinite(ts).all() else None)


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
