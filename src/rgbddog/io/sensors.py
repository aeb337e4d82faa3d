"""Depth frames one at a time, from a recording folder (`io.recording`), an Azure Kinect MKV or a
RealSense .bag: `FrameSource`, the depth-unit conversion and the frame checks every source shares.

A source knows its camera (`cam`, pinhole Intrinsics), its lens distortion (`distortion`, or None), its
frame rate (`fps`, or None) and, where the file says, its length; iterating it yields `Frame`s in frame
order, read when asked, so an hour-long recording is never all in memory. A frame that cannot be read is
left out with its reason in `skipped`; the sequence goes on. Depth in a Frame is (H, W) uint16 millimetres,
0 = no reading (`depth_to_mm`), undistorted to the pinhole camera when the lens has distortion
(`camera.undistort_index`). Layout of the formats and how each finds its camera: docs/recordings.md.

With `color=True` a source also reads each frame's colour image (`Frame.color`, (H_c, W_c, 3) uint8 RGB as
the colour camera took it, not undistorted) and knows the colour camera (`color_camera`, a
`camera.ColorCamera`: intrinsics, lens, depth -> colour R, t) that registers it to the depth
(`segment.rgb`); frames whose colour is missing have color None. Layouts: docs/rgb_masks.md.

The MKV and .bag readers need the optional packages PyAV and rosbags (pip install 'rgbddog[sensors]'),
imported when such a file is opened.
"""
from __future__ import annotations

import importlib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator  # noqa: F401 (Callable: in the Item alias)

import numpy as np

from ..camera import (ColorCamera, Distortion, Intrinsics, azure_color_camera, azure_depth_camera, compose_rigid,
                      invert_rigid, load_camera_model, load_color_camera, pinhole_camera, remap_index, rigid_transform,
                      undistort_index)
from ..errors import InputError

#: the frames (from the start) whose median depth decides whether assumed units are plausible
UNIT_CHECK_FRAMES = 10
#: a depth camera watching a dog: the median valid depth lies in this range (metres)
PLAUSIBLE_DEPTH_M = (0.3, 8.0)
#: depth units (metres per unit) that sensors and tools write, offered when the assumed one is implausible
COMMON_SCALES = (1.0, 0.1, 0.01, 0.001, 0.0005, 0.00025, 0.000125, 0.0001, 0.00005, 0.00001)
SENSORS_EXTRA = "pip install 'rgbddog[sensors]'"


@dataclass(frozen=True)
class Frame:
    """One depth frame: its number, its time in seconds as the file stores it (None where the format
    has none, e.g. folders: time = frame / fps), depth (H, W) uint16 millimetres (0 = no reading), the
    dog's mask (H, W) bool where the recording has one and, when the source reads colour, the colour
    image taken with it: (H_c, W_c, 3) uint8 RGB as stored (distorted; the source's color_camera), or None."""
    frame: int
    timestamp: float | None
    depth_mm: np.ndarray
    mask: np.ndarray | None = None
    color: np.ndarray | None = None


def check_depth_scale(depth_scale) -> float | None:
    """--depth-scale: metres per depth unit (> 0), or None for the format's own."""
    if depth_scale is None:
        return None
    try:
        s = float(depth_scale)
    except (TypeError, ValueError):
        s = float("nan")
    if not (math.isfinite(s) and 0 < s <= 10):
        raise InputError(f"depth scale {depth_scale!r} must be metres per depth unit, > 0 and <= 10 "
                         "(0.001 for millimetres, 0.0001 for 0.1 mm)")
    return s


def file_scale(dtype: np.dtype, depth_scale: float | None) -> float:
    """Metres per unit of depth stored as `dtype`: depth_scale when given, else 0.001 (millimetres) for
    integers and 1.0 (metres) for floats."""
    if depth_scale is not None:
        return depth_scale
    return 1.0 if np.issubdtype(dtype, np.floating) else 0.001


def depth_to_mm(depth: np.ndarray, depth_scale: float | None = None) -> np.ndarray:
    """One depth frame as stored (integer units or float) -> (H, W) uint16 millimetres.
    value * scale (`file_scale`) metres, rounded to the nearest millimetre; no reading (0) where the
    value is not finite, <= 0, rounds to 0 mm, or lies beyond 65.535 m (not clipped to a false wall).
    uint16 millimetres pass through unchanged."""
    if depth.ndim != 2:
        raise InputError(f"depth must be one (H, W) image, got shape {depth.shape}")
    if not (np.issubdtype(depth.dtype, np.integer) or np.issubdtype(depth.dtype, np.floating)) \
            or depth.dtype.itemsize < 2:
        raise InputError(f"depth of type {depth.dtype} is not depth: it must be 16-bit or wider integers, "
                         "or floats in metres (8-bit images have lost the depth values)")
    s = file_scale(depth.dtype, depth_scale)
    if depth.dtype.kind == "u" and depth.dtype.itemsize == 2 and abs(s - 0.001) < 1e-15:
        return depth.astype(np.uint16, copy=False)       # native byte order; no copy when already so
    with np.errstate(invalid="ignore", over="ignore"):
        mm = np.rint(depth.astype(np.float64) * (s * 1000.0))
        bad = ~np.isfinite(mm) | (mm <= 0) | (mm > 65535)
    mm[bad] = 0
    return mm.astype(np.uint16)


def depth_sample_m(depth: np.ndarray, depth_scale: float | None) -> np.ndarray:
    """Valid depth (metres) of every 4th pixel of a raw frame, before any clipping: what the unit check
    looks at."""
    d = np.asarray(depth[::4, ::4], dtype=np.float64)
    d = d[np.isfinite(d) & (d > 0)]
    return d * file_scale(depth.dtype, depth_scale)


def suggest_scale(median_m: float, scale: float) -> float:
    """A depth unit (metres per unit) under which a median read as `median_m` with `scale` becomes
    plausible: the common unit nearest to a 2 m median, else one computed from it."""
    lo, hi = PLAUSIBLE_DEPTH_M
    fits = [c for c in COMMON_SCALES if lo <= median_m * c / scale <= hi]
    if fits:
        return min(fits, key=lambda c: abs(math.log(median_m * c / scale / 2.0)))
    return float(f"{scale * 2.0 / median_m:.2g}")


def check_depth_units(samples: list[np.ndarray], scale: float, where: str) -> None:
    """The median valid depth of the first frames (`depth_sample_m`, read with `scale` metres per unit)
    must lie in PLAUSIBLE_DEPTH_M, else a one-line InputError suggesting --depth-scale. Too little
    depth (< 100 readings) to judge passes."""
    vals = np.concatenate(samples) if samples else np.zeros(0)
    if vals.size < 100:
        return
    med = float(np.median(vals))
    lo, hi = PLAUSIBLE_DEPTH_M
    if lo <= med <= hi:
        return
    unit = {1.0: "metres", 0.001: "millimetres"}.get(scale, f"units of {scale:g} m")
    raise InputError(f"median depth {med:.3g} m in {where}, outside {lo:g}-{hi:g} m: the files are not in {unit}? "
                     f"pass --depth-scale {suggest_scale(med, scale):g} (metres per depth unit)")


def import_optional(module: str, what: str, extra: str = SENSORS_EXTRA):
    """An optional library, or a one-line InputError naming the install (extra: the pip command)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"{what} needs the '{module.split('.')[0]}' package: {extra}") from None


def as_rgb8(image: np.ndarray, where: str = "colour image") -> np.ndarray:
    """A colour image as decoded: (H, W) grey, (H, W, 3) RGB or (H, W, 4) RGBA, uint8 -> (H, W, 3) uint8 RGB."""
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise InputError(f"{where} is {a.dtype}: colour images must be 8-bit")
    if a.ndim == 2:
        return np.repeat(a[..., None], 3, -1)
    if a.ndim == 3 and a.shape[-1] in (3, 4):
        return np.ascontiguousarray(a[..., :3])
    raise InputError(f"{where} has shape {a.shape}: expected (H, W, 3) RGB")


class NearestInTime:
    """The item of a time-ordered stream nearest a time, for times asked in increasing order; holds two
    items, so a long recording is never in memory. items: iterator of (t seconds, item); `at(t, tol)` ->
    the item within tol seconds of t nearest it, or None (a colour frame dropped)."""

    def __init__(self, items):
        self._items = iter(items)
        self._prev = None
        self._next = next(self._items, None)

    def at(self, t: float | None, tol: float):
        if t is None:
            return None
        while self._next is not None and self._next[0] <= t:
            self._prev, self._next = self._next, next(self._items, None)
        best = min((c for c in (self._prev, self._next) if c is not None), key=lambda c: abs(c[0] - t), default=None)
        return best[1] if best is not None and abs(best[0] - t) <= tol else None


#: what a source's `_items` yields: (frame number, timestamp s or None, read() -> (raw depth, mask | None) or
#: (raw depth, mask | None, colour (H_c, W_c, 3) uint8 | None)) or (frame number, timestamp, reason) for a
#: frame already known to be unreadable
Item = tuple[int, float | None, "Callable[[], tuple[np.ndarray, np.ndarray | None]] | str"]


class FrameSource:
    """Frames of one recording, read one at a time (subclasses list them in `_items`).

    cam: pinhole Intrinsics every frame is checked against (a frame of another size is skipped);
    distortion: the lens's Distortion, undone on read (None: none); fps: frames per second or None;
    depth_scale: metres per depth unit in the files, None for the format's default (`file_scale`);
    skipped: [(frame, reason)] of the frames left out so far in the current pass; len(): the number of
    frames where the file says (TypeError otherwise: `length` is None). Iterating again starts a new
    pass. Where the depth unit is assumed (not given, not in the file), the first UNIT_CHECK_FRAMES
    frames are checked for a plausible median depth (`check_depth_units`) before any is yielded.
    color_camera: the `camera.ColorCamera` of the colour images when the source reads colour, else None;
    a colour image of another size than its camera's skips the frame with the reason."""

    def __init__(self, path: Path, cam: Intrinsics, distortion: Distortion | None = None, fps: float | None = None,
                 length: int | None = None, depth_scale: float | None = None, check_units: bool = False,
                 color_camera: ColorCamera | None = None):
        self.path = Path(path)
        self.cam = cam
        self.color_camera = color_camera
        self.distortion = distortion
        self.fps = fps
        self.length = length
        self.depth_scale = depth_scale
        self.check_units = check_units
        self.skipped: list[tuple[int, str]] = []
        self._undistort = undistort_index(cam, distortion) if distortion is not None else None

    def __len__(self) -> int:
        if self.length is None:
            raise TypeError(f"the number of frames in '{self.path.name}' is not known before reading it")
        return self.length

    def __repr__(self) -> str:
        return (f"{type(self).__name__}('{self.path}', {self.cam.width}x{self.cam.height}, fps={self.fps}, "
                f"frames={self.length})")

    def _items(self) -> Iterator[Item]:
        raise NotImplementedError

    def _frame(self, frame: int, timestamp, read) -> tuple[Frame, np.ndarray]:
        """One item -> (its Frame, its depth sample for the unit check); InputError when unreadable."""
        if isinstance(read, str):
            raise InputError(read)
        got = read()
        raw, mask = got[:2]
        color = got[2] if len(got) > 2 else None
        if color is not None:
            color = as_rgb8(color)
            cc = self.color_camera
            if cc is not None and color.shape[:2] != (cc.cam.height, cc.cam.width):
                raise InputError(f"colour image is {color.shape[1]}x{color.shape[0]} but the colour camera is "
                                 f"{cc.cam.width}x{cc.cam.height}")
        if raw.ndim != 2:
            raise InputError(f"depth has shape {raw.shape}: it must be one single-channel (H, W) image")
        if raw.shape != (self.cam.height, self.cam.width):
            raise InputError(f"image is {raw.shape[1]}x{raw.shape[0]} but the intrinsics say "
                             f"{self.cam.width}x{self.cam.height}")
        depth = depth_to_mm(raw, self.depth_scale)
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != depth.shape:
                raise InputError(f"mask is {mask.shape[1]}x{mask.shape[0]} but its depth image is "
                                 f"{depth.shape[1]}x{depth.shape[0]}")
        if self._undistort is not None:
            depth = remap_index(depth, self._undistort)
            mask = None if mask is None else remap_index(mask, self._undistort)
        sample = depth_sample_m(raw, self.depth_scale) if self.check_units else None
        return (Frame(int(frame), None if timestamp is None else float(timestamp), depth, mask, color),
                (sample, raw.dtype))

    def __iter__(self) -> Iterator[Frame]:
        self.skipped = []
        pending, samples, scale = [], [], None
        checking = self.check_units
        for frame, timestamp, read in self._items():
            try:
                f, (sample, dtype) = self._frame(frame, timestamp, read)
            except InputError as e:
                self.skipped.append((int(frame), str(e)))
                continue
            if not checking:
                yield f
                continue
            pending.append(f)
            samples.append(sample)
            scale = file_scale(dtype, self.depth_scale) if scale is None else scale
            if len(pending) >= UNIT_CHECK_FRAMES:
                check_depth_units(samples, scale, f"'{self.path.name}'")
                checking = False
                yield from pending
                pending = []
        if pending:
            check_depth_units(samples, scale, f"'{self.path.name}'")
            yield from pending


# ---------------------------------------------------------------- Azure Kinect MKV

GRAY16 = ("gray16be", "gray16le", "gray16")


def _mkv_depth_stream(container, path: Path):
    """The depth track: the video track named DEPTH (Azure Kinect), else the first 16-bit grey video
    track that is not named IR."""
    video = list(container.streams.video)
    named = [s for s in video if str(s.metadata.get("title", "")).upper() == "DEPTH"]
    if named:
        return named[0]
    grey = [s for s in video if s.codec_context.pix_fmt in GRAY16
            and str(s.metadata.get("title", "")).upper() != "IR"]
    if grey:
        return grey[0]
    tracks = ", ".join(f"{s.metadata.get('title', '?')} ({s.codec_context.pix_fmt})" for s in video) or "none"
    raise InputError(f"'{path.name}' has no depth track (a track named DEPTH or a 16-bit grey video track; "
                     f"its video tracks: {tracks}): record with depth on (k4arecorder --depth-mode NFOV_UNBINNED)")


def _mkv_color_stream(container, path: Path, depth):
    """The colour track: the video track named COLOR (Azure Kinect: MJPEG, BGRA, NV12 or YUY2), else the first
    video track that is neither the depth track, 16-bit grey nor named IR."""
    video = [s for s in container.streams.video if s.index != depth.index]
    named = [s for s in video if str(s.metadata.get("title", "")).upper() == "COLOR"]
    rest = [s for s in video if s.codec_context.pix_fmt not in GRAY16
            and str(s.metadata.get("title", "")).upper() != "IR"]
    if named or rest:
        return (named or rest)[0]
    raise InputError(f"'{path.name}' has no colour track (a video track named COLOR): record with colour on "
                     "(k4arecorder --color-mode 720p) or segment from depth (no RGB model)")


def color_tolerance(fps: float | None) -> float:
    """Seconds a colour frame's time may differ from its depth frame's to be taken with it: half a frame
    period (a capture's two images are exposed together; the next capture is a period away), 1/60 s
    where the frame rate is unknown."""
    return 0.5 / fps if fps else 1.0 / 60.0


class MkvSource(FrameSource):
    """An Azure Kinect recording (k4arecorder's Matroska: a DEPTH track of b16g 16-bit grey frames in
    millimetres) or any MKV with a 16-bit grey depth track. Intrinsics and lens distortion come from the
    calibration.json attachment (`camera.azure_depth_camera`, the depth mode from the K4A_DEPTH_MODE tag
    or the frame size) unless `intrinsics` is given. Timestamps: each frame's pts in seconds; frame
    numbers: round((t - t of the first frame) * fps), so dropped frames leave gaps (the sequence index
    where the frame rate is unknown). color: also read the colour track (`_mkv_color_stream`), each frame
    with the depth frame nearest in time (within `color_tolerance`), its camera from the calibration
    attachment (`camera.azure_color_camera`) or color_camera (`camera.load_color_camera`)."""

    def __init__(self, path: Path, intrinsics=None, depth_scale: float | None = None, color: bool = False,
                 color_camera=None):
        av = import_optional("av", "reading Azure Kinect MKV recordings")
        self._av = av
        try:
            container = av.open(str(path))
        except av.FFmpegError as e:
            raise InputError(f"'{path}' is not a readable MKV ({e.__class__.__name__}: {str(e)[:120]})") from None
        with container:
            stream = _mkv_depth_stream(container, path)
            size = (stream.codec_context.width, stream.codec_context.height)
            calibration = next((bytes(a.data) for a in getattr(container.streams, "attachments", ())
                                if str(getattr(a, "name", "")).lower() == "calibration.json"
                                and getattr(a, "data", None) is not None), None)
            mode = container.metadata.get("K4A_DEPTH_MODE")
            rate = stream.average_rate or stream.guessed_rate or stream.base_rate
            length = stream.frames or None
            self._stream_index = stream.index
            cstream = _mkv_color_stream(container, path, stream) if color else None
            self._color_index = cstream.index if cstream is not None else None
            csize = (cstream.codec_context.width, cstream.codec_context.height) if cstream is not None else None
        if intrinsics is not None:
            cam, dist = load_camera_model(intrinsics, size)
        elif calibration is not None:
            cam, dist = azure_depth_camera(calibration.decode("utf-8", "replace"), mode, size,
                                           f"calibration.json in '{path.name}'")
        else:
            raise InputError(f"'{path.name}' has no calibration.json attachment: pass --intrinsics FILE "
                             "(a camera file or a sensor name such as azure_kinect)")
        fps = float(rate) if rate and float(rate) > 0 else None
        cc = None
        if color and color_camera is not None:
            cc = load_color_camera(color_camera, csize)
        elif color and calibration is not None:
            cc = azure_color_camera(calibration.decode("utf-8", "replace"), csize, f"calibration.json in '{path.name}'")
        elif color:
            raise InputError(f"'{path.name}' has no calibration.json attachment to register its colour to depth: "
                             "pass --color-camera FILE (docs/rgb_masks.md)")
        super().__init__(path, cam, dist, fps, length, depth_scale, check_units=False, color_camera=cc)

    def _color_frames(self, container):
        """(t seconds, decoded colour VideoFrame) of the colour track, decoded in order (inter-frame codecs
        need every packet); undecodable packets are left out (their depth frames get no colour)."""
        av = self._av
        stream = container.streams[self._color_index]
        tb = float(stream.time_base) if stream.time_base else None
        for packet in container.demux(stream):
            if packet.pts is None or not tb:
                continue                                     # the flush packet; no time, no match
            try:
                decoded = packet.decode()
            except av.FFmpegError:
                continue
            for vf in decoded:
                yield (vf.pts if vf.pts is not None else packet.pts) * tb, vf

    def _items(self) -> Iterator[Item]:
        av = self._av
        if self._color_index is None:
            yield from self._depth_items(None)
            return
        with av.open(str(self.path)) as colour:
            yield from self._depth_items(NearestInTime(self._color_frames(colour)))

    def _depth_items(self, colour: NearestInTime | None) -> Iterator[Item]:
        av = self._av
        tol = color_tolerance(self.fps)
        with av.open(str(self.path)) as container:
            stream = container.streams[self._stream_index]
            tb = float(stream.time_base) if stream.time_base else None
            t0, last, n = None, -1, 0
            for packet in container.demux(stream):
                if packet.size == 0 and packet.pts is None:
                    continue                                  # the flush packet
                t = packet.pts * tb if packet.pts is not None and tb else None
                if t is not None and t0 is None:
                    t0 = t
                frame = round((t - t0) * self.fps) if (t is not None and self.fps) else n
                frame = max(frame, last + 1)
                last, n = frame, n + 1
                try:
                    decoded = packet.decode()
                except av.FFmpegError as e:
                    yield frame, t, f"frame cannot be decoded ({e.__class__.__name__})"
                    continue
                if not decoded:
                    yield frame, t, "packet holds no frame"
                    continue
                if colour is None:
                    yield frame, t, (lambda vf=decoded[0]: (self._ndarray(vf), None))
                    continue
                cf = colour.at(t, tol)
                yield frame, t, (lambda vf=decoded[0], cf=cf: (self._ndarray(vf), None,
                                                               None if cf is None else cf.to_ndarray(format="rgb24")))

    @staticmethod
    def _ndarray(vf) -> np.ndarray:
        if vf.format.name not in GRAY16:
            raise InputError(f"frame is {vf.format.name}, not 16-bit grey depth")
        return vf.to_ndarray()


# ---------------------------------------------------------------- RealSense .bag (ROS1)

def _stamp(header) -> float | None:
    st = getattr(header, "stamp", None)
    if st is None:
        return None
    return float(getattr(st, "sec", 0)) + 1e-9 * float(getattr(st, "nanosec", getattr(st, "nsec", 0)))


def image_to_array(msg) -> np.ndarray:
    """A sensor_msgs/Image of depth (16UC1 / mono16 units, 32FC1 metres) -> (H, W) array as stored."""
    enc = str(msg.encoding).lower()
    kinds = {"16uc1": "u2", "mono16": "u2", "32fc1": "f4"}
    if enc not in kinds:
        raise InputError(f"image encoding {msg.encoding} is not depth (16UC1, mono16 or 32FC1)")
    dt = np.dtype((">" if msg.is_bigendian else "<") + kinds[enc])
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < w * dt.itemsize or step % dt.itemsize or data.size < step * h:
        raise InputError(f"image data ({data.size} bytes, step {step}) does not hold {w}x{h} {msg.encoding} pixels")
    return np.frombuffer(data[:step * h].tobytes(), dtype=dt).reshape(h, step // dt.itemsize)[:, :w]


#: colour encodings of sensor_msgs/Image read as colour -> (channels, order of R, G, B among them)
COLOR_ENCODINGS = {"rgb8": (3, (0, 1, 2)), "bgr8": (3, (2, 1, 0)), "rgba8": (4, (0, 1, 2)), "bgra8": (4, (2, 1, 0)),
                   "mono8": (1, (0, 0, 0))}


def color_image_to_rgb(msg) -> np.ndarray:
    """A sensor_msgs/Image of colour (COLOR_ENCODINGS: rgb8, bgr8, rgba8, bgra8, mono8) -> (H, W, 3) uint8 RGB."""
    enc = str(msg.encoding).lower()
    if enc not in COLOR_ENCODINGS:
        raise InputError(f"colour encoding {msg.encoding} is not supported ({', '.join(COLOR_ENCODINGS)}): "
                         "record colour as RGB8 (RealSense Viewer: Stream Format RGB8)")
    ch, order = COLOR_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < w * ch or data.size < step * h:
        raise InputError(f"colour data ({data.size} bytes, step {step}) does not hold {w}x{h} {msg.encoding} pixels")
    img = data[:step * h].reshape(h, step)[:, :w * ch].reshape(h, w, ch)
    return np.ascontiguousarray(img[..., list(order)])


def transform_msg(msg) -> tuple[np.ndarray, np.ndarray]:
    """A geometry_msgs/Transform (unit quaternion x, y, z, w; translation metres) -> (R (3, 3), t (3,))."""
    q = np.array([msg.rotation.x, msg.rotation.y, msg.rotation.z, msg.rotation.w], dtype=np.float64)
    n = np.linalg.norm(q)
    if not (np.isfinite(n) and n > 1e-9):
        raise InputError(f"extrinsics rotation {q.tolist()} is not a quaternion")
    x, y, z, w = q / n
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return R, np.array([msg.translation.x, msg.translation.y, msg.translation.z], dtype=np.float64)


class BagSource(FrameSource):
    """A RealSense SDK recording (.bag, ROS1): the depth topic /device_N/sensor_M/Depth_K/image/data
    (sensor_msgs/Image 16UC1), its camera from .../Depth_K/info/camera_info (K, D, distortion model),
    the depth unit from /device_N/sensor_M/option/Depth Units/value (default 0.001 m, checked as assumed),
    the frame rate from .../Depth_K/info (realsense_msgs/StreamInfo). A ROS bag of any sensor_msgs/Image
    depth topic (name containing 'depth') with a camera_info beside it reads too. camera: pick the depth
    topic containing this text when there are several (default: the first by name). Frame numbers:
    header.seq while it increases (RealSense's frame counter), else the next number; timestamps:
    header.stamp in seconds. color: also read the colour topic (.../Color_K/image/data, else an Image topic
    named 'color' or 'rgb'; `color_image_to_rgb`), each image with the depth frame nearest in header time
    (within `sensors.color_tolerance`), its camera from its camera_info and the depth -> colour extrinsics
    from the two streams' .../tf/REF topics (geometry_msgs/Transform, reference -> stream, as librealsense
    records them), or all of it from color_camera (`camera.load_color_camera`)."""

    def __init__(self, path: Path, intrinsics=None, depth_scale: float | None = None, camera: str | None = None,
                 color: bool = False, color_camera=None):
        rosbag1 = import_optional("rosbags.rosbag1", "reading RealSense .bag recordings")
        typesys = import_optional("rosbags.typesys", "reading RealSense .bag recordings")
        self._rosbag1 = rosbag1
        self._typestore = typesys.get_typestore(typesys.Stores.ROS1_NOETIC)
        self._typesys = typesys
        try:
            reader = rosbag1.Reader(Path(path))
            reader.open()
        except Exception as e:                          # rosbags raises its own ReaderError and others
            raise InputError(f"'{path}' is not a readable ROS1 bag ({e.__class__.__name__}: {str(e)[:120]})") from None
        try:
            topic, conns, cam, dist, units, fps, length = self._inspect(reader, Path(path), intrinsics, camera)
            self.color_topic, self._color_conn_ids, cc = (self._inspect_color(reader, Path(path), topic, color_camera)
                                                          if color else (None, [], None))
        finally:
            reader.close()
        self.topic, self._conn_ids = topic, conns
        scale = depth_scale if depth_scale is not None else units
        super().__init__(path, cam, dist, fps, length, scale, check_units=depth_scale is None and units is None,
                         color_camera=cc)

    def _decode(self, conn, raw):
        if conn.msgtype not in self._typestore.types:
            msgdef = getattr(getattr(conn, "msgdef", None), "data", None) or getattr(conn, "msgdef", "")
            self._typestore.register(self._typesys.get_types_from_msg(str(msgdef), conn.msgtype))
        return self._typestore.deserialize_ros1(raw, conn.msgtype)

    def _first(self, reader, topic: str):
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:                                    # (no connections would mean all of them)
            return None
        for conn, _, raw in reader.messages(connections=conns):
            try:
                return self._decode(conn, raw)
            except Exception:                            # an unreadable side message: as if absent
                return None
        return None

    def _inspect(self, reader, path: Path, intrinsics, camera):
        images = sorted({c.topic for c in reader.connections if c.msgtype == "sensor_msgs/msg/Image"})
        depth = [t for t in images if re.search(r"/Depth_\d+/image/data$", t)] or \
                [t for t in images if "depth" in t.lower()]
        if camera is not None:
            depth = [t for t in depth if camera in t]
        if not depth:
            raise InputError(f"'{path.name}' has no depth image topic (/device_0/sensor_0/Depth_0/image/data"
                             f"{f' containing {camera!r}' if camera else ''}; image topics: {', '.join(images) or 'none'})")
        topic = depth[0]
        conns = [c for c in reader.connections if c.topic == topic]
        base = topic.removesuffix("/image/data") if topic.endswith("/image/data") else topic.rsplit("/", 1)[0]
        info = self._first(reader, base + "/info/camera_info") or self._first(reader, base + "/camera_info")
        if intrinsics is not None:
            cam, dist = load_camera_model(intrinsics)
        elif info is not None:
            where = f"camera_info of {topic} in '{path.name}'"
            cam, dist = pinhole_camera(info.width, info.height, info.K, info.distortion_model, info.D, where)
        else:
            raise InputError(f"'{path.name}' has no camera_info for {topic}: pass --intrinsics FILE")
        units = None
        m = re.match(r"(/device_\d+/sensor_\d+)/", topic)
        if m:
            msg = self._first(reader, m.group(1) + "/option/Depth Units/value")
            if msg is not None and getattr(msg, "data", 0) and float(msg.data) > 0:
                units = float(f"{float(msg.data):.6g}")   # a float32: 0.001 is 0.0010000000475
        fps = None
        stream_info = self._first(reader, base + "/info") if topic.endswith("/image/data") else None
        if stream_info is not None and getattr(stream_info, "fps", 0):
            fps = float(stream_info.fps)
        length = sum(c.msgcount for c in conns) or None
        return topic, [c.id for c in conns], cam, dist, units, fps, length

    def _inspect_color(self, reader, path: Path, depth_topic: str, color_camera):
        """-> (colour topic, its connection ids, its ColorCamera)."""
        images = sorted({c.topic for c in reader.connections if c.msgtype == "sensor_msgs/msg/Image"})
        topics = [t for t in images if re.search(r"/Color_\d+/image/data$", t)] or \
                 [t for t in images if t != depth_topic and ("color" in t.lower() or "rgb" in t.lower())]
        if not topics:
            raise InputError(f"'{path.name}' has no colour image topic (/device_0/sensor_1/Color_0/image/data; image "
                             f"topics: {', '.join(images) or 'none'}): record with the RGB camera on")
        topic = topics[0]
        first = self._first(reader, topic)
        if first is not None:
            color_image_to_rgb(first)                    # an unsupported encoding: one error now, not per frame
        base = topic.removesuffix("/image/data") if topic.endswith("/image/data") else topic.rsplit("/", 1)[0]
        where = f"colour camera of {topic} in '{path.name}'"
        if color_camera is not None:
            size = (int(first.width), int(first.height)) if first is not None else None
            cc = load_color_camera(color_camera, size)
        else:
            info = self._first(reader, base + "/info/camera_info") or self._first(reader, base + "/camera_info")
            if info is None:
                raise InputError(f"'{path.name}' has no camera_info for {topic}: pass --color-camera FILE")
            ccam, cdist = pinhole_camera(info.width, info.height, info.K, info.distortion_model, info.D, where)
            dbase = depth_topic.removesuffix("/image/data")
            R, t = self._extrinsics(reader, dbase, base, path)
            cc = ColorCamera(ccam, cdist, *rigid_transform(R, t, where))
        return topic, [c.id for c in reader.connections if c.topic == topic], cc

    def _extrinsics(self, reader, depth_base: str, color_base: str, path: Path):
        """depth -> colour (R, t) from the streams' tf/REF topics (each the reference stream -> that stream)."""
        def tfs(base):
            out = {}
            for t in sorted({c.topic for c in reader.connections if c.topic.startswith(base + "/tf/")}):
                msg = self._first(reader, t)
                if msg is not None and hasattr(msg, "rotation"):
                    out[t.rsplit("/", 1)[1]] = transform_msg(msg)
            return out
        d, c = tfs(depth_base), tfs(color_base)
        ref = next((k for k in d if k in c), None)
        if ref is None:
            raise InputError(f"'{path.name}' has no depth-to-colour extrinsics ({depth_base}/tf/0 and "
                             f"{color_base}/tf/0): pass --color-camera FILE with R_depth_to_color, t_depth_to_color")
        return compose_rigid(*invert_rigid(*d[ref]), *c[ref])

    def _color_messages(self, reader):
        """(header time s, colour message) of the colour topic in bag order; undecodable ones left out."""
        conns = [c for c in reader.connections if c.id in self._color_conn_ids]
        for conn, _, raw in reader.messages(connections=conns):
            try:
                msg = self._decode(conn, raw)
            except Exception:                            # a corrupt message: that frame gets no colour
                continue
            t = _stamp(msg.header)
            if t is not None:
                yield t, msg

    def _items(self) -> Iterator[Item]:
        if not self._color_conn_ids:
            yield from self._depth_items(None)
            return
        with self._rosbag1.Reader(self.path) as colour:
            yield from self._depth_items(NearestInTime(self._color_messages(colour)))

    def _depth_items(self, colour: NearestInTime | None) -> Iterator[Item]:
        tol = color_tolerance(self.fps)
        with self._rosbag1.Reader(self.path) as reader:
            conns = [c for c in reader.connections if c.id in self._conn_ids]
            last = -1
            for conn, _, raw in reader.messages(connections=conns):
                try:
                    msg = self._decode(conn, raw)
                except Exception as e:                   # a corrupt message: skipped, the bag goes on
                    last += 1
                    yield last, None, f"message cannot be decoded ({e.__class__.__name__})"
                    continue
                seq = int(getattr(msg.header, "seq", 0))
                frame = seq if seq > last else last + 1
                last = frame
                t = _stamp(msg.header)
                if colour is None:
                    yield frame, t, (lambda msg=msg: (image_to_array(msg), None))
                    continue
                cm = colour.at(t, tol)
                yield frame, t, (lambda msg=msg, cm=cm: (image_to_array(msg), None,
                                                         None if cm is None else color_image_to_rgb(cm)))
