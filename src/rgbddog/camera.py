"""Pinhole depth cameras: intrinsics, sensors, poses, camera files, projection and back-projection.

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


def load_camera(spec) -> Intrinsics:
    """A sensor name (kinect_v2, azure_kinect, realsense_d435), a JSON file with width, height, fx, fy,
    cx, cy, a dict of those, an Intrinsics, or None for the Kinect v2."""
    if spec is None:
        return KINECT_V2
    if isinstance(spec, Intrinsics):
        return spec.validate()
    if isinstance(spec, dict):
        return intrinsics_from_dict(spec)
    spec = str(spec)
    if spec in SENSORS:
        return SENSORS[spec]
    path = Path(spec)
    if not path.is_file():
        raise InputError(f"camera '{spec}' is neither a sensor ({', '.join(SENSORS)}) nor a file")
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise InputError(f"camera file '{spec}' is not valid JSON; it needs width, height, fx, fy, cx, cy") from None
    if not isinstance(d, dict):
        raise InputError(f"camera file '{spec}' is not a JSON object with width, height, fx, fy, cx, cy")
    return intrinsics_from_dict(d, f"camera file '{spec}'")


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
