"""Colour frames in the readers (docs/rgb_masks.md): a folder's color/, an Azure Kinect MKV's COLOR track with
the colour camera of its calibration.json, a RealSense .bag's Color_0 topic with its camera_info and tf
extrinsics; the colour camera files. MKV and .bag are written here with PyAV and rosbags and read back;
skipped where those are not installed."""
import json
import struct

import numpy as np
import pytest
from PIL import Image

from rgbddog.camera import (AZURE_COLOR_MODES, AZURE_DEPTH_MODES, ColorCamera, Intrinsics, azure_color_camera,
                            load_color_camera)
from rgbddog.errors import InputError
from rgbddog.io.recording import depth_png, open_recording, read_recording

DEPTH = Intrinsics(64, 48, 60.5, 60.7, 31.2, 24.1)
COLOR = Intrinsics(96, 72, 88.0, 88.5, 47.0, 36.5)
BINNED = Intrinsics(320, 288, 252.1, 252.2, 161.3, 170.4)      # an NFOV_2X2BINNED depth camera
C720 = Intrinsics(1280, 720, 601.5, 601.0, 640.7, 363.2)       # a 720p colour camera


def rot(ax, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[ax]


R_DC, T_DC = rot("y", 1.0) @ rot("x", -0.5), np.array([-0.032, -0.002, 0.004])   # depth -> colour, metres


def colour_images(n, shape=(72, 96), seed=1):
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (*shape, 3)).astype(np.uint8) for _ in range(n)]


def depth_frames(n, shape=(48, 64), seed=0):
    rng = np.random.default_rng(seed)
    return [rng.integers(500, 4000, shape).astype(np.uint16) for _ in range(n)]


def color_camera_json(cam=COLOR, R=R_DC, t=T_DC, **extra):
    return dict(width=cam.width, height=cam.height, fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy,
                R_depth_to_color=np.asarray(R).tolist(), t_depth_to_color=list(t), **extra)


def write_folder(root, n=3, colour_frames=(0, 1), jpg=(1,), camera=True):
    (root / "depth").mkdir(parents=True)
    (root / "color").mkdir()
    (root / "intrinsics.json").write_text(json.dumps(dict(width=64, height=48, fx=60.5, fy=60.7, cx=31.2, cy=24.1)))
    if camera:
        (root / "color_camera.json").write_text(json.dumps(color_camera_json()))
    depths, colours = depth_frames(n), smooth_colour(n, (72, 96))           # smooth: JPEG keeps them
    for k in range(n):
        (root / "depth" / f"{k:06d}.png").write_bytes(depth_png(depths[k] / 1000.0))
        if k in colour_frames:
            Image.fromarray(colours[k]).save(root / "color" / f"{k:06d}.{'jpg' if k in jpg else 'png'}", quality=95)
    return depths, colours


# ---------------------------------------------------------------- folders

def test_folder_with_color(tmp_path):
    depths, colours = write_folder(tmp_path)
    src = open_recording(tmp_path, color=True)
    cc = src.color_camera
    assert cc.cam == COLOR and cc.distortion is None
    assert np.allclose(cc.rotation, R_DC) and np.allclose(cc.translation, T_DC)
    got = list(src)
    assert [f.frame for f in got] == [0, 1, 2] and src.skipped == []
    assert (got[0].color == colours[0]).all()                             # PNG: exact
    assert got[1].color.shape == (72, 96, 3) and np.abs(got[1].color.astype(int) - colours[1]).mean() < 12   # JPEG
    assert got[2].color is None                                           # no colour for frame 2: depth goes on
    assert all((f.depth_mm == d).all() for f, d in zip(got, depths))
    # without colour, as today: no colour read, no colour camera needed
    plain = open_recording(tmp_path)
    assert plain.color_camera is None and all(f.color is None for f in plain)
    assert read_recording(tmp_path).frames.tolist() == [0, 1, 2]


def test_folder_color_problems(tmp_path):
    write_folder(tmp_path / "a", camera=False)
    with pytest.raises(InputError, match="no colour camera.*color_camera.json.*--color-camera"):
        open_recording(tmp_path / "a", color=True)
    (tmp_path / "cam.json").write_text(json.dumps(color_camera_json()))
    assert open_recording(tmp_path / "a", color=True, color_camera=tmp_path / "cam.json").color_camera.cam == COLOR
    with pytest.raises(InputError, match="colour camera was given without colour"):
        open_recording(tmp_path / "a", color_camera=tmp_path / "cam.json")
    write_folder(tmp_path / "b", colour_frames=(), jpg=())
    with pytest.raises(InputError, match="no colour images in"):
        open_recording(tmp_path / "b", color=True)
    # a colour image of another size: that frame is skipped with the reason, the others read
    write_folder(tmp_path / "c", colour_frames=(0, 1), jpg=())
    Image.fromarray(np.zeros((10, 12, 3), np.uint8)).save(tmp_path / "c" / "color" / "000001.png")
    src = open_recording(tmp_path / "c", color=True)
    assert [f.frame for f in src] == [0, 2] and "colour image '000001.png' is 12x10" in src.skipped[0][1]
    # two colour files of one frame
    Image.fromarray(np.zeros((72, 96, 3), np.uint8)).save(tmp_path / "c" / "color" / "000000.jpg")
    with pytest.raises(InputError, match="both frame 0"):
        open_recording(tmp_path / "c", color=True)


def test_color_camera_files(tmp_path):
    p = tmp_path / "c.json"
    p.write_text(json.dumps(color_camera_json(distortion_model="plumb_bob", D=[0.1, -0.05, 0.001, 0.0, 0.0])))
    cc = load_color_camera(p, (96, 72))
    assert cc.distortion.model == "opencv" and np.allclose(cc.distortion.coeffs[:3], [0.1, -0.05, 0.001])
    with pytest.raises(InputError, match="colour images are 100x72 but the colour camera is 96x72"):
        load_color_camera(p, (100, 72))
    ros = {"image_width": 96, "image_height": 72, "camera_matrix": {"data": COLOR.K.reshape(-1).tolist()},
           "distortion_model": "plumb_bob", "distortion_coefficients": {"data": [0, 0, 0, 0, 0]},
           "R_depth_to_color": np.asarray(R_DC).reshape(-1).tolist(), "t_depth_to_color": list(T_DC)}
    assert load_color_camera(ros).cam == COLOR
    no_rotation = {k: v for k, v in color_camera_json().items() if k != "R_depth_to_color"}
    for bad, match in [(dict(color_camera_json(), t_depth_to_color=[-32.0, -2.0, 4.0]), "metres"),
                       (dict(color_camera_json(), R_depth_to_color=[[1, 0, 0], [0, 2, 0], [0, 0, 1]]), "not a rotation"),
                       (no_rotation, "needs R_depth_to_color")]:
        with pytest.raises(InputError, match=match):
            load_color_camera(bad)
    with pytest.raises(InputError, match="not found"):
        load_color_camera(tmp_path / "nothing.json")


# ---------------------------------------------------------------- Azure Kinect

def azure_calibration_rgb(depth=BINNED, mode="NFOV_2X2BINNED", color=C720, color_mode="720P",
                          R_d=np.eye(3), t_d=np.zeros(3), k_c=(0.0,) * 6):
    """A calibration.json as the Azure Kinect writes it: both cameras normalised by their sensors (0-cornered)
    with their Rt (world -> camera, metres); the mode-specific cameras are `depth` and `color`."""
    (bw, bh), (ox, oy), _ = AZURE_DEPTH_MODES[mode]
    dp = [(depth.cx + 0.5 + ox) / bw, (depth.cy + 0.5 + oy) / bh, depth.fx / bw, depth.fy / bh] + [0.0] * 10
    (cw, ch), (cox, coy), _ = AZURE_COLOR_MODES[color_mode]
    cp = [(color.cx + 0.5 + cox) / cw, (color.cy + 0.5 + coy) / ch, color.fx / cw, color.fy / ch, *k_c, 0, 0, 0, 0]
    # world -> colour = (depth -> colour) o (world -> depth)
    R_c, t_c = R_DC @ R_d, R_DC @ t_d + T_DC
    rt = lambda R, t: {"Rotation": np.asarray(R).reshape(-1).tolist(), "Translation": list(t)}
    intr = lambda p: {"ModelType": "CALIBRATION_LensDistortionModelBrownConrady", "ModelParameterCount": 14,
                      "ModelParameters": p}
    cams = [{"Location": "CALIBRATION_CameraLocationD0", "MetricRadius": 1.7, "SensorWidth": 1024,
             "SensorHeight": 1024, "Intrinsics": intr(dp), "Rt": rt(R_d, t_d)},
            {"Location": "CALIBRATION_CameraLocationPV0", "MetricRadius": 1.7, "SensorWidth": 4096,
             "SensorHeight": 3072, "Intrinsics": intr(cp), "Rt": rt(R_c, t_c)}]
    return {"CalibrationInformation": {"Cameras": cams, "InertialSensors": []}}


def test_azure_color_camera():
    R_d, t_d = rot("z", 0.3), np.array([0.001, -0.002, 0.0005])       # the depth camera need not be the world
    calib = azure_calibration_rgb(R_d=R_d, t_d=t_d, k_c=(0.1, -0.05, 0.0, 0.0, 0.0, 0.0))
    cc = azure_color_camera(calib, (1280, 720))
    assert isinstance(cc, ColorCamera) and (cc.cam.width, cc.cam.height) == (1280, 720)
    assert np.allclose([cc.cam.fx, cc.cam.fy, cc.cam.cx, cc.cam.cy], [601.5, 601.0, 640.7, 363.2], atol=1e-6)
    assert np.allclose(cc.rotation, R_DC, atol=1e-9) and np.allclose(cc.translation, T_DC, atol=1e-9)
    assert cc.distortion.model == "opencv" and cc.distortion.max_radius == 1.7
    # the same calibration at 1080p: the 4:3 image scaled by 1.5, cropped by 180 rows
    c1080 = azure_color_camera(calib, (1920, 1080)).cam
    assert np.isclose(c1080.fx, 601.5 * 1.5) and np.isclose(c1080.cy, ((363.2 + 0.5 + 120) / 960 * 1440) - 180 - 0.5)
    with pytest.raises(InputError, match="no Azure Kinect colour resolution"):
        azure_color_camera(calib, (640, 480))
    calib["CalibrationInformation"]["Cameras"].pop()
    with pytest.raises(InputError, match="CALIBRATION_CameraLocationPV0"):
        azure_color_camera(calib, (1280, 720))


def write_mkv_with_color(path, depths, dpts, colours, cpts, calibration):
    """k4arecorder's layout: a DEPTH track (b16g, written as raw gray16be and its fourcc patched, as
    tests/io/test_sensors.py does) and a COLOR track of MJPEG, both at 30 fps, with calibration.json."""
    av = pytest.importorskip("av")
    h, w = depths[0].shape
    with av.open(str(path), "w", format="matroska", options={"allow_raw_vfw": "1"}) as c:
        if not hasattr(c, "add_attachment"):
            pytest.skip("this PyAV cannot write attachments (PyAV >= 14 can)")
        d = c.add_stream("rawvideo", rate=30)
        d.width, d.height, d.pix_fmt = w, h, "gray16be"
        d.metadata["title"] = "DEPTH"
        col = c.add_stream("mjpeg", rate=30)
        col.height, col.width = colours[0].shape[:2]
        col.pix_fmt = "yuvj420p"
        col.metadata["title"] = "COLOR"
        c.add_attachment("calibration.json", "application/octet-stream", json.dumps(calibration).encode())
        c.metadata["K4A_DEPTH_MODE"] = "NFOV_2X2BINNED"
        for img, t in zip(colours, cpts):
            vf = av.VideoFrame.from_ndarray(img, format="rgb24").reformat(format="yuvj420p")
            vf.pts = t
            for p in col.encode(vf):
                c.mux(p)
        for f, t in zip(depths, dpts):
            vf = av.VideoFrame.from_ndarray(f, format="gray16be")
            vf.pts = t
            for p in d.encode(vf):
                c.mux(p)
        for s in (d, col):
            for p in s.encode():
                c.mux(p)
    data = path.read_bytes()
    at = data.find(struct.pack("<Iii", 40, w, -h))
    assert at > 0
    path.write_bytes(data[:at + 16] + b"b16g" + data[at + 20:])


def smooth_colour(n, shape):
    """Colour images JPEG keeps (smooth gradients, a different one per frame)."""
    v, u = np.mgrid[0:shape[0], 0:shape[1]]
    return [np.stack([(u * 255 // shape[1] + 40 * k) % 256, v * 255 // shape[0], np.full(shape, 60 * k % 256)],
                     -1).astype(np.uint8) for k in range(n)]


def test_azure_mkv_with_color_track(tmp_path):
    depths = depth_frames(4, (288, 320))
    colours = smooth_colour(4, (720, 1280))
    path = tmp_path / "dog.mkv"
    write_mkv_with_color(path, depths, [0, 1, 2, 3], [colours[k] for k in (0, 1, 3)], [0, 1, 3],
                         azure_calibration_rgb())                           # colour of frame 2 dropped
    src = open_recording(path, color=True)
    cc = src.color_camera
    assert (cc.cam.width, cc.cam.height) == (1280, 720) and np.allclose(cc.translation, T_DC)
    got = list(src)
    assert [f.frame for f in got] == [0, 1, 2, 3] and src.skipped == []
    assert all((f.depth_mm == d).all() for f, d in zip(got, depths))
    assert got[2].color is None
    for k in (0, 1, 3):
        assert got[k].color.shape == (720, 1280, 3)
        assert np.abs(got[k].color.astype(int) - colours[k]).mean() < 6, k    # MJPEG is lossy
    assert all(f.color is None for f in open_recording(path))              # without colour: as before


# ---------------------------------------------------------------- RealSense .bag

def quaternion(R):
    """Rotation matrix -> (x, y, z, w) (R near identity)."""
    w = np.sqrt(1 + np.trace(R)) / 2
    return (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w


def write_bag_with_color(path, depths, colours, color_stamps, tf=True, encoding="rgb8"):
    """The RealSense SDK's layout: Depth_0 (sensor_0) and Color_0 (sensor_1) image/data, their camera_info,
    and their extrinsics tf/0 (reference stream -> stream; here the reference is a third frame so that both
    transforms matter)."""
    pytest.importorskip("rosbags")
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    stamp = lambda s: T["builtin_interfaces/msg/Time"](sec=1700000000 + int(s), nanosec=int(round((s % 1) * 1e9)))
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)

    def info(cam):
        K = cam.K.reshape(-1)
        P = np.array([cam.fx, 0, cam.cx, 0, 0, cam.fy, cam.cy, 0, 0, 0, 1.0, 0])
        return T["sensor_msgs/msg/CameraInfo"](
            header=T["std_msgs/msg/Header"](seq=0, stamp=stamp(0), frame_id=""), height=cam.height, width=cam.width,
            distortion_model="Brown Conrady", D=np.zeros(5), K=K, R=np.eye(3).reshape(-1), P=P, binning_x=0,
            binning_y=0, roi=roi)

    def transform(R, t):
        x, y, z, w = quaternion(R)
        return T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=t[0], y=t[1], z=t[2]),
                                                rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))
    R_rd, t_rd = rot("y", -2.0), np.array([0.01, 0.0, 0.0])                # reference -> depth
    R_rc, t_rc = R_DC @ R_rd, R_DC @ t_rd + T_DC                             # reference -> colour
    d, c = "/device_0/sensor_0/Depth_0", "/device_0/sensor_1/Color_0"
    with Writer(path) as bag:
        conns = {}

        def put(topic, msgtype, msg, ns=0):
            if topic not in conns:
                conns[topic] = bag.add_connection(topic, msgtype, typestore=ts)
            bag.write(conns[topic], 1_700_000_000_000_000_000 + ns, ts.serialize_ros1(msg, msgtype))
        put(d + "/info/camera_info", "sensor_msgs/msg/CameraInfo", info(DEPTH))
        put(c + "/info/camera_info", "sensor_msgs/msg/CameraInfo", info(COLOR))
        if tf:
            put(d + "/tf/0", "geometry_msgs/msg/Transform", transform(R_rd, t_rd))
            put(c + "/tf/0", "geometry_msgs/msg/Transform", transform(R_rc, t_rc))
        events = [(k / 30, "d", k) for k in range(len(depths))] + [(s, "c", k) for k, s in enumerate(color_stamps)]
        for s, kind, k in sorted(events):
            hdr = T["std_msgs/msg/Header"](seq=k + 1, stamp=stamp(s), frame_id="")
            if kind == "d":
                img = depths[k]
                put(d + "/image/data", "sensor_msgs/msg/Image", T["sensor_msgs/msg/Image"](
                    header=hdr, height=img.shape[0], width=img.shape[1], encoding="16UC1", is_bigendian=0,
                    step=2 * img.shape[1], data=np.frombuffer(img.astype("<u2").tobytes(), np.uint8)), int(s * 1e9))
            else:
                img = colours[k] if encoding == "rgb8" else colours[k][..., ::-1]
                put(c + "/image/data", "sensor_msgs/msg/Image", T["sensor_msgs/msg/Image"](
                    header=hdr, height=img.shape[0], width=img.shape[1], encoding=encoding, is_bigendian=0,
                    step=3 * img.shape[1], data=np.ascontiguousarray(img).reshape(-1)), int(s * 1e9))


def test_realsense_bag_with_color(tmp_path):
    depths, colours = depth_frames(4), colour_images(3)
    # colour 4 ms after its depth frame (within half a period); none near frame 2
    write_bag_with_color(tmp_path / "dog.bag", depths, colours, [0.004, 1 / 30 + 0.004, 3 / 30 + 0.004],
                         encoding="bgr8")
    src = open_recording(tmp_path / "dog.bag", depth_scale=0.001, color=True)
    cc = src.color_camera
    assert cc.cam == COLOR and cc.distortion is None
    assert np.allclose(cc.rotation, R_DC, atol=1e-6) and np.allclose(cc.translation, T_DC, atol=1e-6)
    got = list(src)
    assert [f.frame for f in got] == [1, 2, 3, 4]
    assert (got[0].color == colours[0]).all() and (got[1].color == colours[1]).all()
    assert got[2].color is None and (got[3].color == colours[2]).all()
    assert all((f.depth_mm == d).all() for f, d in zip(got, depths))
    write_bag_with_color(tmp_path / "notf.bag", depths, colours, [0, 1 / 30, 2 / 30], tf=False)
    with pytest.raises(InputError, match="no depth-to-colour extrinsics.*--color-camera"):
        open_recording(tmp_path / "notf.bag", color=True)
    (tmp_path / "cam.json").write_text(json.dumps(color_camera_json()))
    src = open_recording(tmp_path / "notf.bag", color=True, color_camera=tmp_path / "cam.json")
    assert np.allclose(src.color_camera.translation, T_DC) and (next(iter(src)).color == colours[0]).all()


def test_folder_with_azure_calibration_as_intrinsics(tmp_path):
    """A folder exported from an Azure Kinect: intrinsics.json is its calibration.json, which also holds the
    colour camera and the depth -> colour extrinsics."""
    (tmp_path / "depth").mkdir()
    (tmp_path / "color").mkdir()
    (tmp_path / "intrinsics.json").write_text(json.dumps(azure_calibration_rgb()))
    (tmp_path / "depth" / "000000.png").write_bytes(depth_png(depth_frames(1, (288, 320))[0] / 1000.0))
    img = smooth_colour(1, (720, 1280))[0]
    Image.fromarray(img).save(tmp_path / "color" / "000000.png")
    src = open_recording(tmp_path, color=True)
    assert (src.cam.width, src.cam.height) == (320, 288) and np.isclose(src.cam.fx, BINNED.fx)
    assert np.allclose([src.color_camera.cam.fx, src.color_camera.cam.cx], [C720.fx, C720.cx])
    assert np.allclose(src.color_camera.rotation, R_DC) and (next(iter(src)).color == img).all()
