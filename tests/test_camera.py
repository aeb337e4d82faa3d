"""Camera files (every format load_camera_model recognises) and lens distortion."""
import json

import numpy as np
import pytest

from rgbddog.camera import (AZURE_DEPTH_MODES, Distortion, Intrinsics, azure_depth_camera, distort_normalised,
                            load_camera, load_camera_model, make_distortion, remap_index, undistort_index)
from rgbddog.errors import InputError

CAM = Intrinsics(160, 120, 120.0, 121.0, 79.5, 59.5)
PLUMB_BOB = [-0.25, 0.07, 0.001, -0.002, 0.01]


def test_our_json_and_open3d_json(tmp_path):
    (tmp_path / "ours.json").write_text(json.dumps({"width": 160, "height": 120, "fx": 120, "fy": 121,
                                                    "cx": 79.5, "cy": 59.5}))
    assert load_camera_model(tmp_path / "ours.json") == (CAM, None)
    # Open3D's PinholeCameraIntrinsic JSON: the 3x3 matrix column-major
    (tmp_path / "o3d.json").write_text(json.dumps({"width": 160, "height": 120,
                                                   "intrinsic_matrix": [120, 0, 0, 0, 121, 0, 79.5, 59.5, 1]}))
    assert load_camera(tmp_path / "o3d.json") == CAM


def test_ros_camera_info_yaml(tmp_path):
    pytest.importorskip("yaml")
    (tmp_path / "ros.yaml").write_text(
        "image_width: 160\nimage_height: 120\ncamera_name: depth\n"
        "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [120, 0, 79.5, 0, 121, 59.5, 0, 0, 1]\n"
        f"distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: {PLUMB_BOB}\n"
        "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n")
    cam, dist = load_camera_model(tmp_path / "ros.yaml")
    assert cam == CAM
    # plumb_bob (k1 k2 p1 p2 k3) -> OpenCV's order padded to 8
    assert dist == Distortion("opencv", tuple(PLUMB_BOB + [0.0, 0.0, 0.0]))
    assert load_camera(tmp_path / "ros.yaml") == CAM     # load_camera: the pinhole part only


@pytest.mark.parametrize("suffix", ["yml", "xml"])
def test_opencv_filestorage(tmp_path, suffix):
    cv2 = pytest.importorskip("cv2")
    path = str(tmp_path / f"calib.{suffix}")
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 160)
    fs.write("image_height", 120)
    fs.write("camera_matrix", CAM.K)
    fs.write("distortion_coefficients", np.array([PLUMB_BOB]))
    fs.release()
    cam, dist = load_camera_model(path)
    assert cam == CAM and np.allclose(dist.coeffs[:5], PLUMB_BOB)
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)       # K and no distortion: pinhole
    fs.write("K", CAM.K)
    fs.write("image_width", 160)
    fs.write("image_height", 120)
    fs.release()
    assert load_camera_model(path) == (CAM, None)


def azure_calibration(cam: Intrinsics, mode: str, k=(0.0,) * 6, p1=0.0, p2=0.0, radius=1.7) -> dict:
    """A calibration.json as the Azure Kinect writes it (the depth camera normalised by the 1024x1024
    sensor, 0-cornered) whose mode-specific camera is `cam`."""
    (bw, bh), (ox, oy), _ = AZURE_DEPTH_MODES[mode]
    params = [(cam.cx + 0.5 + ox) / bw, (cam.cy + 0.5 + oy) / bh, cam.fx / bw, cam.fy / bh, *k, 0.0, 0.0, p2, p1]
    depth = {"Location": "CALIBRATION_CameraLocationD0", "Purpose": "CALIBRATION_CameraPurposeDepth",
             "MetricRadius": radius, "SensorWidth": 1024, "SensorHeight": 1024,
             "Intrinsics": {"ModelType": "CALIBRATION_LensDistortionModelBrownConrady",
                            "ModelParameterCount": 14, "ModelParameters": params},
             "Rt": {"Rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1], "Translation": [0, 0, 0]}}
    colour = {"Location": "CALIBRATION_CameraLocationPV0", "Purpose": "CALIBRATION_CameraPurposePhotoVideo",
              "Intrinsics": {"ModelType": "CALIBRATION_LensDistortionModelBrownConrady", "ModelParameterCount": 14,
                             "ModelParameters": [0.5, 0.5, 0.47, 0.62] + [0.0] * 10}}
    return {"CalibrationInformation": {"Cameras": [colour, depth], "InertialSensors": []}}


def test_azure_kinect_calibration(tmp_path):
    nfov = Intrinsics(640, 576, 504.2, 504.3, 321.1, 330.9)
    d = azure_calibration(nfov, "NFOV_UNBINNED", k=(0.5, -0.1, 0.01, 0.8, -0.05, 0.02), p1=1e-4, p2=-2e-4)
    cam, dist = azure_depth_camera(d, "NFOV_UNBINNED")
    assert cam.width == 640 and cam.height == 576
    assert np.allclose([cam.fx, cam.fy, cam.cx, cam.cy], [504.2, 504.3, 321.1, 330.9], atol=1e-9)
    # JSON order k1..k6, codx, cody, p2, p1 -> OpenCV k1 k2 p1 p2 k3 k4 k5 k6
    assert dist.model == "opencv" and dist.max_radius == 1.7
    assert np.allclose(dist.coeffs, [0.5, -0.1, 1e-4, -2e-4, 0.01, 0.8, -0.05, 0.02])
    # the same sensor in the binned mode: half the focal length, the principal point by the SDK's rule
    binned, _ = azure_depth_camera(d, "K4A_DEPTH_MODE_NFOV_2X2BINNED")
    assert (binned.width, binned.height) == (320, 288)
    assert np.isclose(binned.fx, 504.2 / 2) and np.isclose(binned.cx, (321.1 + 0.5 + 192) / 2 - 96 - 0.5)
    # as a camera file: the mode from the image size, NFOV_UNBINNED without one
    (tmp_path / "calibration.json").write_text(json.dumps(d))
    assert load_camera(tmp_path / "calibration.json") == cam
    assert load_camera_model(tmp_path / "calibration.json", image_size=(320, 288))[0] == binned
    with pytest.raises(InputError, match="depth mode 'OFF'"):
        azure_depth_camera(d, "OFF")
    with pytest.raises(InputError, match="CALIBRATION_CameraLocationD0"):
        azure_depth_camera({"CalibrationInformation": {"Cameras": []}})


def test_unknown_camera_files_name_the_formats(tmp_path):
    for text in ("not json", "- 1\n- 2\n", '{"focal": 3}', "<html></html>"):
        (tmp_path / "c.txt").write_text(text)
        with pytest.raises(InputError, match="ROS camera_info YAML") as e:
            load_camera(tmp_path / "c.txt")
        assert "\n" not in str(e.value)
    (tmp_path / "bin").write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(InputError, match="not a text file"):
        load_camera(tmp_path / "bin")
    (tmp_path / "skew.json").write_text(json.dumps({"width": 160, "height": 120,
                                                    "intrinsic_matrix": [120, 0, 0, 5, 121, 0, 79.5, 59.5, 1]}))
    with pytest.raises(InputError, match="skew"):
        load_camera(tmp_path / "skew.json")


def test_distortion_models():
    assert make_distortion("plumb_bob", [0, 0, 0, 0, 0]) is None         # all zero: a pinhole camera
    assert make_distortion("Brown Conrady", [0.1, 0, 0, 0, 0]).model == "opencv"   # RealSense's spelling
    assert make_distortion("equidistant", [0.1, 0.01, 0, 0]).model == "fisheye"
    with pytest.raises(InputError, match="Inverse Brown Conrady"):
        make_distortion("Inverse Brown Conrady", [0.1, 0, 0, 0, 0])
    with pytest.raises(InputError, match="thin prism"):
        make_distortion("opencv", [0.1] * 12)


@pytest.mark.parametrize("dist", [Distortion("opencv", (-0.3, 0.08, 0.002, -0.001, 0.0, 0.0, 0.0, 0.0)),
                                  Distortion("opencv", (0.2, -0.3, 0.0, 0.0, 0.1, 0.3, -0.2, 0.15)),
                                  Distortion("fisheye", (0.05, -0.01, 0.002, 0.0))])
def test_undistort_index_matches_opencv(dist):
    cv2 = pytest.importorskip("cv2")
    idx = undistort_index(CAM, dist)
    img = np.arange(CAM.width * CAM.height, dtype=np.float32).reshape(CAM.height, CAM.width) + 1
    ours = remap_index(img, idx)
    D = np.array(dist.coeffs)
    if dist.model == "fisheye":
        m1, m2 = cv2.fisheye.initUndistortRectifyMap(CAM.K, D, np.eye(3), CAM.K, (CAM.width, CAM.height), cv2.CV_32FC1)
    else:
        m1, m2 = cv2.initUndistortRectifyMap(CAM.K, D, None, CAM.K, (CAM.width, CAM.height), cv2.CV_32FC1)
    theirs = cv2.remap(img, m1, m2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    assert (ours == theirs).mean() > 0.99                # ties at half pixels may round the other way


def test_undistortion_straightens_a_plane():
    """A tilted plane seen through a barrel lens: read through the pinhole model it bends; undistorted
    it comes back as the plane, to the nearest-pixel resampling."""
    dist = Distortion("opencv", (-0.3, 0.08, 0.002, -0.001, 0.0, 0.0, 0.0, 0.0))
    v, u = np.mgrid[0:CAM.height, 0:CAM.width].astype(float)
    xd, yd = (u - CAM.cx) / CAM.fx, (v - CAM.cy) / CAM.fy
    x, y = xd.copy(), yd.copy()                           # the ideal ray of each observed pixel
    for _ in range(50):
        fx_, fy_ = distort_normalised(x, y, dist)
        x, y = x + (xd - fx_), y + (yd - fy_)
    plane = lambda x: 1.5 / (1 - 0.5 * x)                # z = 1.5 + 0.5 X: depth along the optical axis
    observed = np.round(plane(x) * 1000).astype(np.uint16)
    truth = plane((u - CAM.cx) / CAM.fx) * 1000
    straight = remap_index(observed, undistort_index(CAM, dist)).astype(float)
    ok = straight > 0
    assert ok.mean() > 0.8
    err = np.abs(straight - truth)[ok]
    assert np.median(err) < 3 and err.max() < 12          # within a pixel of a 4-13 mm/pixel slope
    assert np.abs(observed - truth).max() > 100           # read as pinhole, the plane is bent
