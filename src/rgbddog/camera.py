"""Pinhole depth cameras: intrinsics, lens distortion, sensors, poses, camera files, projection and
back-projection.

Camera frame: OpenCV axes (x right, y down, z forward), metres. World frame:
the motion's (y up). A camera pose is the rigid map world -> camera:
``p_cam = R @ p_world + t``. Pixel (u, v) of a camera point: u = fx x/z + cx,
v = fy y/z + cy, with (0, 0) the centre of the top-left pixel.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def validate(self) -> "Intrinsics":
        if not (16 <= self.width <= 8192 and 16 <= self.height <= 8192):
            raise InputError(f"camera size {self.width}x{self.height} must be 16..8192 pixels each way")
        if not (self.fx > 0 and self.fy > 0 and math.isfinite(self.fx) and math.isfinite(self.fy)):
            raise InputError(f"camera focal lengths fx={self.fx}, fy={self.fy} must be positive pixels")
        if not (0 <= self.cx <= self.width and 0 <= self.cy <= self.height):
            raise InputError(f"principal point ({self.cx}, {self.cy}) must lie inside the {self.width}x{self.height} image")
        return self

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


#: Kinect v2 depth camera (libfreenect2 defaults, rounded); others by camera file.
KINECT_V2 = Intrinsics(512, 424, 365.0, 365.0, 256.0, 212.0)
#: Azure Kinect NFOV unbinned and RealSense D435 depth at 848x480 (typical factory values).
AZURE_KINECT_NFOV = Intrinsics(640, 576, 504.0, 504.0, 320.0, 288.0)
REALSENSE_D435 = Intrinsics(848, 480, 425.0, 425.0, 424.0, 240.0)
SENSORS = {"kinect_v2": KINECT_V2, "azure_kinect": AZURE_KINECT_NFOV, "realsense_d435": REALSENSE_D435}


def intrinsics_from_dict(d: dict, where: str = "intrinsics") -> Intrinsics:
    """{width, height, fx, fy, cx, cy, ...} -> validated Intrinsics (other keys, e.g. a pose, ignored)."""
    try:
        cam = Intrinsics(int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]),
                         float(d["cx"]), float(d["cy"]))
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{where}: missing or bad field {e}; it needs width, height, fx, fy, cx, cy") from None
    return cam.validate()


# ---------------------------------------------------------------- lens distortion

#: distortion model names of ROS, RealSense, OpenCV and Kalibr -> the two models undistorted here
_OPENCV_MODELS = ("opencv", "plumb_bob", "rational_polynomial", "brown_conrady", "radtan", "radial_tangential")
_FISHEYE_MODELS = ("fisheye", "equidistant", "kannala_brandt4", "kannala_brandt")


@dataclass(frozen=True)
class Distortion:
    """Lens distortion of a camera, the map from ideal (pinhole) to observed image points.
    model: "opencv" (coeffs k1, k2, p1, p2[, k3[, k4, k5, k6]]: OpenCV's rational model, ROS plumb_bob /
    rational_polynomial, RealSense and Azure Kinect Brown-Conrady) or "fisheye" (k1..k4, OpenCV's
    equidistant model). max_radius: the largest normalised radius (x/z, y/z) the calibration is valid for
    (Azure Kinect's metric radius), None for no limit."""
    model: str
    coeffs: tuple
    max_radius: float | None = None


def make_distortion(model: str | None, coeffs, max_radius: float | None = None,
                    where: str = "camera") -> Distortion | None:
    """A distortion model name (ROS, RealSense, OpenCV, Kalibr spellings) and its coefficients ->
    a Distortion, or None when every coefficient is 0 (a pinhole camera)."""
    try:
        c = [float(x) for x in (coeffs if coeffs is not None else [])]
    except (TypeError, ValueError):
        raise InputError(f"{where}: distortion coefficients must be numbers, got {coeffs!r}") from None
    if not all(math.isfinite(x) for x in c):
        raise InputError(f"{where}: distortion coefficients must be finite, got {c}")
    if not any(c):
        return None
    name = (model or "opencv").strip().lower().replace(" ", "_").replace("-", "_")
    if name in _OPENCV_MODELS:
        if len(c) > 8 and any(c[8:]):
            raise InputError(f"{where}: {len(c)} distortion coefficients (thin prism or tilt terms) are not supported; "
                             "recalibrate with the 5- or 8-coefficient model")
        if len(c) < 4:
            raise InputError(f"{where}: distortion model {model} needs at least k1, k2, p1, p2, got {len(c)} coefficients")
        return Distortion("opencv", tuple((c + [0.0] * 8)[:8]), max_radius)
    if name in _FISHEYE_MODELS:
        if len(c) != 4:
            raise InputError(f"{where}: fisheye distortion needs 4 coefficients (k1..k4), got {len(c)}")
        return Distortion("fisheye", tuple(c), max_radius)
    raise InputError(f"{where}: distortion model '{model}' with non-zero coefficients is not supported "
                     f"(supported: {', '.join(_OPENCV_MODELS + _FISHEYE_MODELS)}); undistort the images first")


def distort_normalised(x: np.ndarray, y: np.ndarray, dist: Distortion) -> tuple[np.ndarray, np.ndarray]:
    """Ideal normalised image points (x/z, y/z) -> where the lens puts them (still normalised)."""
    if dist.model == "fisheye":
        k1, k2, k3, k4 = dist.coeffs
        r = np.hypot(x, y)
        th = np.arctan(r)
        th2 = th * th
        thd = th * (1 + th2 * (k1 + th2 * (k2 + th2 * (k3 + th2 * k4))))
        s = np.where(r > 1e-12, thd / np.maximum(r, 1e-12), 1.0)
        return x * s, y * s
    k1, k2, p1, p2, k3, k4, k5, k6 = dist.coeffs
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def undistort_index(cam: Intrinsics, dist: Distortion) -> np.ndarray:
    """For each pixel of the pinhole image `cam` (same size and K as the distorted one), the flat index
    of the nearest pixel of the distorted image that sees the same ray, or -1 where none does (outside
    the image, or beyond the calibration's max_radius). The same map as OpenCV's
    initUndistortRectifyMap(K, D, None, K) sampled with INTER_NEAREST: depth values are picked, never
    blended across an edge. Depth z (along the optical axis) is unchanged by undistortion."""
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
    x, y = (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy
    xd, yd = distort_normalised(x, y, dist)
    ud = np.floor(cam.fx * xd + cam.cx + 0.5)
    vd = np.floor(cam.fy * yd + cam.cy + 0.5)
    ok = np.isfinite(ud) & np.isfinite(vd) & (ud >= 0) & (ud < cam.width) & (vd >= 0) & (vd < cam.height)
    if dist.max_radius is not None:
        ok &= x * x + y * y <= dist.max_radius ** 2
    idx = np.full((cam.height, cam.width), -1, np.int64)
    idx[ok] = vd[ok].astype(np.int64) * cam.width + ud[ok].astype(np.int64)
    return idx


def remap_index(image: np.ndarray, index: np.ndarray) -> np.ndarray:
    """`image` (H, W) resampled by an `undistort_index` map; -1 -> 0 (no reading / not the dog)."""
    flat = image.reshape(-1)
    out = flat[np.maximum(index, 0)]
    out[index < 0] = 0
    return out.reshape(index.shape)


# ---------------------------------------------------------------- camera files

#: Azure Kinect depth modes: (calibration image binned resolution, crop offset, output resolution), as the
#: Azure Kinect SDK's transformation_get_mode_specific_depth_camera_calibration converts the raw calibration
AZURE_DEPTH_MODES = {
    "NFOV_2X2BINNED": ((512, 512), (96, 90), (320, 288)),
    "NFOV_UNBINNED": ((1024, 1024), (192, 180), (640, 576)),
    "WFOV_2X2BINNED": ((512, 512), (0, 0), (512, 512)),
    "WFOV_UNBINNED": ((1024, 1024), (0, 0), (1024, 1024)),
    "PASSIVE_IR": ((1024, 1024), (0, 0), (1024, 1024)),
}

CAMERA_FORMATS = ("rgbddog JSON (width, height, fx, fy, cx, cy)", "Open3D intrinsic JSON", "ROS camera_info YAML",
                  "OpenCV calibration YAML/XML", "Azure Kinect calibration JSON")


def _azure_json(calibration, where: str):
    """An Azure calibration as JSON text or bytes -> its dict (a dict passes through); bad JSON: InputError."""
    if isinstance(calibration, (str, bytes)):
        try:
            return json.loads(calibration)
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise InputError(f"{where} is not valid JSON") from None
    return calibration


def azure_depth_camera(calibration, depth_mode: str | None = None, image_size: tuple[int, int] | None = None,
                       where: str = "Azure Kinect calibration") -> tuple[Intrinsics, Distortion | None]:
    """Azure Kinect calibration JSON (text or parsed: CalibrationInformation.Cameras[], the depth camera at
    Location CALIBRATION_CameraLocationD0) -> the depth camera of one depth mode in pixels.
    ModelParameters are [cx, cy, fx, fy, k1..k6, codx, cody, p2, p1(, metric_radius)], normalised by the
    1024x1024 sensor with (0, 0) at the top-left pixel's corner; as the SDK does, they are scaled to the
    mode's binned resolution, shifted by its crop offset and by -0.5 px (OpenCV's pixel-centre convention).
    depth_mode: NFOV_UNBINNED, NFOV_2X2BINNED, WFOV_UNBINNED, WFOV_2X2BINNED or PASSIVE_IR; None: the mode
    whose resolution is image_size (W, H), else NFOV_UNBINNED (the recorder's default).
    codx, cody (the old Rational6KT model's centre of distortion, 0 for Brown-Conrady) are ignored."""
    calibration = _azure_json(calibration, where)
    try:
        cams = calibration["CalibrationInformation"]["Cameras"]
        cam = next(c for c in cams if c.get("Location") == "CALIBRATION_CameraLocationD0")
        p = [float(x) for x in cam["Intrinsics"]["ModelParameters"]]
        model = str(cam["Intrinsics"].get("ModelType", "CALIBRATION_LensDistortionModelBrownConrady"))
    except (KeyError, TypeError, ValueError, AttributeError, StopIteration):
        raise InputError(f"{where}: no depth camera (CalibrationInformation.Cameras[] with Location "
                         "CALIBRATION_CameraLocationD0 and Intrinsics.ModelParameters)") from None
    if len(p) < 14:
        raise InputError(f"{where}: the depth camera has {len(p)} ModelParameters, expected 14 "
                         "(cx, cy, fx, fy, k1..k6, codx, cody, p2, p1)")
    if not ("BrownConrady" in model or "Rational6KT" in model):
        raise InputError(f"{where}: lens model {model} is not supported (BrownConrady or Rational6KT)")
    if depth_mode is None:
        depth_mode = next((m for m, (_, _, out) in AZURE_DEPTH_MODES.items()
                           if image_size is not None and tuple(out) == tuple(image_size)), "NFOV_UNBINNED")
    mode = str(depth_mode).upper().removeprefix("K4A_DEPTH_MODE_")
    if mode not in AZURE_DEPTH_MODES:
        raise InputError(f"{where}: depth mode '{depth_mode}' has no depth camera "
                         f"(one of {', '.join(AZURE_DEPTH_MODES)})")
    (bw, bh), (ox, oy), (w, h) = AZURE_DEPTH_MODES[mode]
    cx, cy, fx, fy = p[0] * bw - ox - 0.5, p[1] * bh - oy - 0.5, p[2] * bw, p[3] * bh
    k1, k2, k3, k4, k5, k6, _codx, _cody, p2, p1 = p[4:14]
    radius = cam.get("MetricRadius", p[14] if len(p) > 14 else None)
    radius = float(radius) if radius and float(radius) > 0 else None
    return (Intrinsics(w, h, fx, fy, cx, cy).validate(),
            make_distortion("opencv", [k1, k2, p1, p2, k3, k4, k5, k6], radius, where))


def pinhole_camera(width, height, K, dist_model, dist_coeffs, where: str) -> tuple[Intrinsics, Distortion | None]:
    """Image size, a 3x3 camera matrix (9 numbers, row-major) and distortion -> (Intrinsics, Distortion)."""
    try:
        k = [float(x) for x in np.asarray(K, dtype=np.float64).reshape(-1)]
        if len(k) != 9:
            raise ValueError
        cam = Intrinsics(int(width), int(height), k[0], k[4], k[2], k[5])
    except (TypeError, ValueError):
        raise InputError(f"{where}: needs the image width and height and a 3x3 camera matrix, "
                         f"got width {width!r}, height {height!r}, matrix {K!r}") from None
    if abs(k[1]) > 1e-9 * max(abs(k[0]), 1.0):
        raise InputError(f"{where}: the camera matrix has skew {k[1]}; only skew-free cameras are supported")
    coeffs = None if dist_coeffs is None else np.asarray(dist_coeffs, dtype=np.float64).reshape(-1)
    return cam.validate(), make_distortion(dist_model, coeffs, None, where)


def _matrix_data(node):
    """A matrix as ROS YAML or a dict-parsed OpenCV file stores it ({rows, cols, data} or a list) -> data."""
    if isinstance(node, dict):
        return node.get("data")
    return node


def _camera_from_dict(d: dict, where: str, image_size=None) -> tuple[Intrinsics, Distortion | None]:
    """A parsed camera file (any JSON/YAML format of CAMERA_FORMATS) -> (Intrinsics, Distortion | None)."""
    if "CalibrationInformation" in d:
        return azure_depth_camera(d, None, image_size, where)
    if "intrinsic_matrix" in d:                           # Open3D: column-major 3x3
        m = d["intrinsic_matrix"]
        try:
            K = np.asarray(m, dtype=np.float64).reshape(3, 3).T
        except (TypeError, ValueError):
            raise InputError(f"{where}: intrinsic_matrix must be 9 numbers (Open3D, column-major), got {m!r}") from None
        return pinhole_camera(d.get("width"), d.get("height"), K, None, None, where)
    if "camera_matrix" in d or "K" in d:                  # ROS camera_info YAML (or a CameraInfo as a dict)
        K = _matrix_data(d.get("camera_matrix", d.get("K")))
        D = _matrix_data(d.get("distortion_coefficients", d.get("D")))
        return pinhole_camera(d.get("image_width", d.get("width")), d.get("image_height", d.get("height")), K,
                        d.get("distortion_model"), D, where)
    if any(k in d for k in ("width", "height", "fx", "fy", "cx", "cy")):
        return intrinsics_from_dict(d, where), None
    raise InputError(f"{where}: not a known camera file ({'; '.join(CAMERA_FORMATS)})")


def _opencv_storage(path: Path, where: str) -> tuple[Intrinsics, Distortion | None]:
    """An OpenCV FileStorage file (YAML or XML, as cv2.FileStorage writes a calibration)."""
    try:
        import cv2
    except ImportError:
        raise InputError(f"{where} is an OpenCV calibration file: reading it needs OpenCV "
                         "(pip install opencv-python-headless)") from None
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:          # OpenCV raises SystemError on some malformed files
        raise InputError(f"{where}: OpenCV cannot parse it ({str(e).strip().splitlines()[-1][:120]})") from None
    try:
        def node(*names):
            for n in names:
                nd = fs.getNode(n)
                if not nd.empty():
                    return nd
            return None

        def value(nd):
            if nd is None:
                return None
            if nd.isMap():
                try:
                    m = nd.mat()                      # an opencv-matrix
                except cv2.error:
                    m = None
                if m is not None:
                    return m
                nd = nd.getNode("data")               # a ROS-style {rows, cols, data} map
                if nd.empty():
                    return None
            if nd.isSeq():
                return [nd.at(i).real() for i in range(nd.size())]
            if nd.isString():
                return nd.string()
            return nd.real()

        K = value(node("camera_matrix", "K", "cameraMatrix", "intrinsic_matrix", "M"))
        D = value(node("distortion_coefficients", "D", "dist_coeffs", "distCoeffs", "distortion"))
        w, h = value(node("image_width", "width")), value(node("image_height", "height"))
        size = value(node("image_size", "imageSize"))
        model = value(node("distortion_model"))
    finally:
        fs.release()
    if (w is None or h is None) and size is not None and len(np.asarray(size).reshape(-1)) == 2:
        w, h = np.asarray(size).reshape(-1)
    if K is None:
        raise InputError(f"{where}: no camera matrix (camera_matrix or K) in the OpenCV file")
    return pinhole_camera(w, h, K, model if isinstance(model, str) else None, D, where)


def _yaml(text: str, path: Path, where: str):
    """Plain YAML (ROS camera_info) -> dict: PyYAML, else OpenCV's FileStorage reader, else an InputError."""
    try:
        import yaml
    except ImportError:
        try:
            import cv2  # noqa: F401 (FileStorage reads ROS YAML too)
        except ImportError:
            raise InputError(f"{where} looks like YAML: reading it needs PyYAML (pip install pyyaml)") from None
        return None                                       # the caller reads it with cv2.FileStorage
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return "bad"


def load_camera_model(spec, image_size: tuple[int, int] | None = None) -> tuple[Intrinsics, Distortion | None]:
    """Anything `load_camera` takes -> (pinhole Intrinsics, lens Distortion or None). Camera files are
    recognised by their content: rgbddog JSON, Open3D intrinsic JSON, ROS camera_info YAML, OpenCV
    calibration YAML/XML (cv2.FileStorage), Azure Kinect calibration JSON (image_size (W, H) picks its
    depth mode, else NFOV_UNBINNED). A dict may be any of the JSON/YAML layouts."""
    if spec is None:
        return KINECT_V2, None
    if isinstance(spec, Intrinsics):
        return spec.validate(), None
    if isinstance(spec, dict):
        return _camera_from_dict(spec, "intrinsics", image_size)
    spec = str(spec)
    if spec in SENSORS:
        return SENSORS[spec], None
    path = Path(spec)
    if not path.is_file():
        raise InputError(f"camera '{spec}' is neither a sensor ({', '.join(SENSORS)}) nor a file")
    where = f"camera file '{spec}'"
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise InputError(f"{where} is not a text file; camera files are {'; '.join(CAMERA_FORMATS)}") from None
    head = text.lstrip()
    if not head:
        raise InputError(f"{where} is empty; camera files are {'; '.join(CAMERA_FORMATS)}")
    if head.startswith(("{", "[")):
        try:
            d = json.loads(text)
        except json.JSONDecodeError:
            raise InputError(f"{where} is not valid JSON; it needs width, height, fx, fy, cx, cy") from None
    elif head.startswith(("%YAML", "<?xml", "<opencv_storage")) or "opencv-matrix" in text:
        return _opencv_storage(path, where)
    else:
        d = _yaml(text, path, where)
        if d is None:
            return _opencv_storage(path, where)
    if not isinstance(d, dict):
        raise InputError(f"{where} is not a camera file: expected one of {'; '.join(CAMERA_FORMATS)}")
    return _camera_from_dict(d, where, image_size)


def load_camera(spec) -> Intrinsics:
    """A sensor name (kinect_v2, azure_kinect, realsense_d435), a camera file (`load_camera_model`: rgbddog
    JSON with width, height, fx, fy, cx, cy; Open3D, ROS, OpenCV or Azure Kinect calibration files), a dict
    of those, an Intrinsics, or None for the Kinect v2 -> the pinhole intrinsics (lens distortion, if the
    file has any, is dropped here: `io.sensors.open_recording` undistorts the frames)."""
    return load_camera_model(spec)[0]


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Camera at `eye` looking at `target` (world points, y up) -> (R, t) world -> camera."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)               # right: forward x up (y down in the image)
    if np.linalg.norm(x) < 1e-9:
        raise InputError("the camera looks straight up or down; lower its elevation below 89 degrees")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


def orbit_pose(target, heading: float, azimuth_deg: float, elevation_deg: float, distance: float):
    """Camera on a sphere around `target`: azimuth 0 = in front of a dog facing `heading`
    (radians about y, 0 = +z), 90 = on its left; elevation above horizontal."""
    if not 0.1 <= distance <= 50:
        raise InputError(f"camera distance {distance} m must be 0.1..50 m")
    if not -89 <= elevation_deg <= 89:
        raise InputError(f"camera elevation {elevation_deg} must be -89..89 degrees")
    a = heading + math.radians(azimuth_deg)
    e = math.radians(elevation_deg)
    # in front of the dog is its +z; its left is +x (rotate +z by +90 degrees about y)
    offset = distance * np.array([math.sin(a) * math.cos(e), math.sin(e), math.cos(a) * math.cos(e)])
    return look_at(np.asarray(target) + offset, target)


def project(points_cam: np.ndarray, cam: Intrinsics) -> np.ndarray:
    """(..., 3) camera points -> (..., 2) pixel coordinates (u, v)."""
    p = np.asarray(points_cam)
    return np.stack([cam.fx * p[..., 0] / p[..., 2] + cam.cx, cam.fy * p[..., 1] / p[..., 2] + cam.cy], -1)


def back_project(u, v, z, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Pixels (u, v) (arrays of one shape, (0, 0) the centre of the top-left pixel) at depths z (metres,
    along the optical axis) -> (..., 3) camera points: the inverse of `project`."""
    u, v, z = np.asarray(u), np.asarray(v), np.asarray(z)
    return np.stack(np.broadcast_arrays((u - cx) / fx * z, (v - cy) / fy * z, z), -1)


# ---------------------------------------------------------------- the colour camera beside a depth camera

#: Azure Kinect colour resolutions: (calibration image binned resolution, crop offset, output resolution), as
#: the Azure Kinect SDK's transformation_get_mode_specific_color_camera_calibration converts the raw (4:3)
#: colour calibration; the 16:9 modes are the 4:3 image cropped top and bottom
AZURE_COLOR_MODES = {
    "720P": ((1280, 960), (0, 120), (1280, 720)),
    "1080P": ((1920, 1440), (0, 180), (1920, 1080)),
    "1440P": ((2560, 1920), (0, 240), (2560, 1440)),
    "1536P": ((2048, 1536), (0, 0), (2048, 1536)),
    "2160P": ((3840, 2880), (0, 360), (3840, 2160)),
    "3072P": ((4096, 3072), (0, 0), (4096, 3072)),
}
#: the farthest a colour camera may sit from its depth camera (m): sensors are centimetres apart, a rig of
#: separate cameras a metre or two; more is a translation in millimetres taken for metres
MAX_BASELINE_M = 2.0


@dataclass(frozen=True)
class ColorCamera:
    """A colour camera registered to a depth camera. cam: its pinhole intrinsics (pixels of the colour
    image as stored); distortion: its lens (None: pinhole), applied when projecting into it (colour
    images are never undistorted); R (9 numbers, row-major) and t (3, metres): the rigid map from the
    depth camera's frame to the colour camera's, p_color = R @ p_depth + t (OpenCV axes both)."""
    cam: Intrinsics
    distortion: Distortion | None
    R: tuple
    t: tuple

    @property
    def rotation(self) -> np.ndarray:
        return np.asarray(self.R, dtype=np.float64).reshape(3, 3)

    @property
    def translation(self) -> np.ndarray:
        return np.asarray(self.t, dtype=np.float64)


def rigid_transform(R, t, where: str = "colour camera") -> tuple[tuple, tuple]:
    """A rotation (3x3 or 9 numbers, row-major) and a translation (3 numbers, metres) -> (R, t) as tuples,
    checked: finite, R a rotation (orthonormal, det +1, to 1e-3), |t| <= MAX_BASELINE_M."""
    try:
        r = np.asarray(R, dtype=np.float64).reshape(3, 3)
        tt = np.asarray(t, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise InputError(f"{where}: the depth-to-colour rotation must be 3x3 (or 9 numbers) and the translation "
                         f"3 numbers in metres, got {R!r} and {t!r}") from None
    if not (np.isfinite(r).all() and np.isfinite(tt).all()):
        raise InputError(f"{where}: the depth-to-colour rotation and translation must be finite numbers")
    if np.abs(r @ r.T - np.eye(3)).max() > 1e-3 or np.linalg.det(r) < 0:
        raise InputError(f"{where}: the depth-to-colour rotation {r.round(4).tolist()} is not a rotation matrix "
                         "(orthonormal, determinant +1); give it row-major")
    if np.linalg.norm(tt) > MAX_BASELINE_M:
        raise InputError(f"{where}: the colour camera is {np.linalg.norm(tt):.3g} m from the depth camera "
                         f"(more than {MAX_BASELINE_M:g} m): the translation must be metres (millimetres / 1000)")
    return tuple(float(x) for x in r.reshape(-1)), tuple(float(x) for x in tt)


def compose_rigid(R_ab, t_ab, R_bc, t_bc) -> tuple[np.ndarray, np.ndarray]:
    """a -> b then b -> c (p_b = R_ab p_a + t_ab, ...) -> a -> c as (R (3, 3), t (3,))."""
    R_ab, R_bc = np.asarray(R_ab, float).reshape(3, 3), np.asarray(R_bc, float).reshape(3, 3)
    return R_bc @ R_ab, R_bc @ np.asarray(t_ab, float).reshape(3) + np.asarray(t_bc, float).reshape(3)


def invert_rigid(R, t) -> tuple[np.ndarray, np.ndarray]:
    """p_b = R p_a + t -> the map b -> a as (R.T, -R.T t)."""
    R = np.asarray(R, float).reshape(3, 3)
    return R.T, -R.T @ np.asarray(t, float).reshape(3)


def _azure_camera_entry(cams, locations):
    for c in cams:
        if isinstance(c, dict) and (c.get("Location") in locations or c.get("Purpose") in locations):
            return c
    return None


def _azure_rt(entry, where) -> tuple[np.ndarray, np.ndarray]:
    try:
        rt = entry["Rt"]
        return (np.asarray([float(x) for x in rt["Rotation"]]).reshape(3, 3),
                np.asarray([float(x) for x in rt["Translation"]]).reshape(3))
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{where}: a camera has no Rt (Rotation: 9 numbers, Translation: 3 numbers in metres)") from None


def azure_color_camera(calibration, color_size: tuple[int, int],
                       where: str = "Azure Kinect calibration") -> ColorCamera:
    """Azure Kinect calibration JSON (text or parsed) -> the colour camera (Location
    CALIBRATION_CameraLocationPV0) for colour images of color_size (W, H), registered to the depth camera
    (CALIBRATION_CameraLocationD0). As the SDK does: the raw colour intrinsics are normalised by the 4:3
    sensor (a legacy 16:9 calibration is first taken to 4:3), scaled to the resolution's binned image,
    shifted by its crop offset and by -0.5 px (AZURE_COLOR_MODES); ModelParameters as for the depth camera
    (`azure_depth_camera`). Each camera's Rt is world -> camera in metres, so depth -> colour is
    Rt_colour o Rt_depth^-1."""
    calibration = _azure_json(calibration, where)
    try:
        cams = calibration["CalibrationInformation"]["Cameras"]
    except (KeyError, TypeError):
        raise InputError(f"{where}: no CalibrationInformation.Cameras list") from None
    depth = _azure_camera_entry(cams, ("CALIBRATION_CameraLocationD0", "CALIBRATION_CameraPurposeDepth"))
    color = _azure_camera_entry(cams, ("CALIBRATION_CameraLocationPV0", "CALIBRATION_CameraPurposePhotoVideo"))
    if depth is None or color is None:
        raise InputError(f"{where}: needs the depth camera (CALIBRATION_CameraLocationD0) and the colour camera "
                         "(CALIBRATION_CameraLocationPV0); pass --color-camera FILE")
    try:
        p = [float(x) for x in color["Intrinsics"]["ModelParameters"]]
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{where}: the colour camera has no Intrinsics.ModelParameters") from None
    if len(p) < 14:
        raise InputError(f"{where}: the colour camera has {len(p)} ModelParameters, expected 14 "
                         "(cx, cy, fx, fy, k1..k6, codx, cody, p2, p1)")
    mode = next((m for m, (_, _, out) in AZURE_COLOR_MODES.items() if tuple(out) == tuple(color_size)), None)
    if mode is None:
        raise InputError(f"{where}: colour images of {color_size[0]}x{color_size[1]} are no Azure Kinect colour "
                         f"resolution ({', '.join(f'{o[0]}x{o[1]}' for _, _, o in AZURE_COLOR_MODES.values())})")
    cx, cy, fx, fy = p[:4]
    sw, sh = color.get("SensorWidth", 4096), color.get("SensorHeight", 3072)
    if int(sw) * 9 // 16 == int(sh):                    # a legacy 16:9 calibration: to the 4:3 image it crops
        cy, fy = (cy * 2304 + 384) / 3072, fy * 2304 / 3072
    (bw, bh), (ox, oy), (w, h) = AZURE_COLOR_MODES[mode]
    cam = Intrinsics(w, h, fx * bw, fy * bh, cx * bw - ox - 0.5, cy * bh - oy - 0.5).validate()
    k1, k2, k3, k4, k5, k6, _codx, _cody, p2, p1 = p[4:14]
    radius = color.get("MetricRadius", p[14] if len(p) > 14 else None)
    radius = float(radius) if radius and float(radius) > 0 else None
    dist = make_distortion("opencv", [k1, k2, p1, p2, k3, k4, k5, k6], radius, where)
    R, t = compose_rigid(*invert_rigid(*_azure_rt(depth, where)), *_azure_rt(color, where))
    return ColorCamera(cam, dist, *rigid_transform(R, t, where))


def _text_camera_dict(path: Path, where: str) -> dict:
    """A JSON or YAML file (PyYAML) -> dict, or a one-line InputError."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        raise InputError(f"{where} is not a readable text file (JSON or YAML)") from None
    if text.lstrip().startswith(("{", "[")):
        try:
            d = json.loads(text)
        except json.JSONDecodeError:
            raise InputError(f"{where} is not valid JSON") from None
    else:
        d = _yaml(text, path, where)
        if d is None or isinstance(d, str):
            raise InputError(f"{where} is neither JSON nor YAML that PyYAML reads (pip install pyyaml)")
    if not isinstance(d, dict):
        raise InputError(f"{where} is not a colour camera file (a JSON/YAML mapping)")
    return d


def load_color_camera(spec, color_size: tuple[int, int] | None = None) -> ColorCamera:
    """A colour camera (docs/rgb_masks.md): a ColorCamera, a dict or a JSON/YAML file that is either an
    Azure Kinect calibration.json (the colour camera of color_size (W, H), registered to the depth camera)
    or a camera (any JSON/YAML layout `load_camera_model` reads: rgbddog JSON, Open3D, ROS camera_info;
    distortion as `distortion_model` + `distortion_coefficients` or `D`) with `R_depth_to_color` (3x3
    or 9 numbers, row-major) and `t_depth_to_color` (3 numbers, metres): p_color = R p_depth + t.
    color_size: the colour images' size, checked against the camera's."""
    if isinstance(spec, ColorCamera):
        cc = spec
    else:
        where = "colour camera"
        if isinstance(spec, dict):
            d = spec
        else:
            path = Path(str(spec))
            where = f"colour camera file '{spec}'"
            if not path.is_file():
                raise InputError(f"{where} not found (a JSON/YAML camera with R_depth_to_color, t_depth_to_color, "
                                 "or an Azure Kinect calibration.json)")
            d = _text_camera_dict(path, where)
        if "CalibrationInformation" in d:
            if color_size is None:
                raise InputError(f"{where}: an Azure Kinect calibration needs the colour image size to pick its mode")
            return azure_color_camera(d, color_size, where)
        if "R_depth_to_color" not in d or "t_depth_to_color" not in d:
            raise InputError(f"{where}: needs R_depth_to_color (3x3, row-major) and t_depth_to_color (3 numbers, "
                             "metres) beside the intrinsics, or pass an Azure Kinect calibration.json")
        cam, dist = _camera_from_dict(d, where, color_size)
        if dist is None and ("distortion_coefficients" in d or "D" in d):
            dist = make_distortion(d.get("distortion_model"),
                                   _matrix_data(d.get("distortion_coefficients", d.get("D"))), None, where)
        cc = ColorCamera(cam, dist, *rigid_transform(d["R_depth_to_color"], d["t_depth_to_color"], where))
    if color_size is not None and tuple(color_size) != (cc.cam.width, cc.cam.height):
        raise InputError(f"colour images are {color_size[0]}x{color_size[1]} but the colour camera is "
                         f"{cc.cam.width}x{cc.cam.height}: pass the colour camera of this resolution (--color-camera)")
    return cc


def depth_rays(cam: Intrinsics) -> np.ndarray:
    """(H, W, 2) normalised image coordinates (x/z, y/z) of each pixel of a pinhole depth camera: a depth
    pixel at z metres is the camera point z * (x, y, 1)."""
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
    return np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy], -1)


def depth_to_color(depth_m: np.ndarray, cam: Intrinsics, color: ColorCamera,
                   rays: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each depth reading lands in the colour image. depth_m (H, W) metres (0 = no reading) of the
    pinhole depth camera `cam`; rays: `depth_rays(cam)` when computed once per recording. Each reading is
    back-projected (metres, OpenCV axes), moved into the colour camera (R, t), projected with its
    intrinsics and lens distortion and rounded to the nearest colour pixel. -> (pixels (N,) flat indices
    into the (H_depth, W_depth) image of the readings that land inside the colour image, their colour pixel
    flat indices (N,) into (H_color, W_color), their depth along the colour camera's axis (N,) metres).
    Points behind the colour camera, off its image or beyond its calibration's metric radius are left out."""
    rays = depth_rays(cam) if rays is None else rays
    z = np.asarray(depth_m, dtype=np.float64).reshape(-1)
    pix = np.flatnonzero(np.isfinite(z) & (z > 0))
    z = z[pix]
    xd, yd = rays[..., 0].reshape(-1)[pix] * z, rays[..., 1].reshape(-1)[pix] * z
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = color.rotation
    t0, t1, t2 = color.translation
    zc = r20 * xd + r21 * yd + r22 * z + t2           # written out: a BLAS (N, 3) @ (3, 3) is slower here
    front = zc > 1e-6
    pix, xd, yd, z, zc = pix[front], xd[front], yd[front], z[front], zc[front]
    x = (r00 * xd + r01 * yd + r02 * z + t0) / zc
    y = (r10 * xd + r11 * yd + r12 * z + t1) / zc
    ok = np.ones(len(pix), bool)
    d = color.distortion
    if d is not None:
        if d.max_radius is not None:
            ok &= x * x + y * y <= d.max_radius ** 2
        x, y = distort_normalised(x, y, d)
    c = color.cam
    uc = np.floor(c.fx * x + c.cx + 0.5)
    vc = np.floor(c.fy * y + c.cy + 0.5)
    ok &= np.isfinite(uc) & np.isfinite(vc) & (uc >= 0) & (uc < c.width) & (vc >= 0) & (vc < c.height)
    return pix[ok], vc[ok].astype(np.int64) * c.width + uc[ok].astype(np.int64), zc[ok]
