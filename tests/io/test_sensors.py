"""Sensor recordings: Azure Kinect MKV (PyAV) and RealSense .bag (rosbags), each written here with the
library and read back; skipped where the optional package is not installed (pip install 'rgbddog[sensors]')."""
import json
import struct

import numpy as np
import pytest

from rgbddog.camera import Intrinsics
from rgbddog.errors import InputError
from rgbddog.io.recording import open_recording, read_recording

BINNED = Intrinsics(320, 288, 252.1, 252.2, 161.3, 170.4)     # an NFOV_2X2BINNED depth camera
SMALL = Intrinsics(64, 48, 60.5, 60.7, 31.2, 24.1)


def azure_calibration(*args, **kw):
    """tests/test_camera.py's Azure Kinect calibration.json writer (the tests are not a package)."""
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location("_test_camera", Path(__file__).parents[1] / "test_camera.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.azure_calibration(*args, **kw)


def depth_frames(n, shape=(288, 320), seed=0):
    rng = np.random.default_rng(seed)
    return [rng.integers(500, 4000, shape).astype(np.uint16) for _ in range(n)]


# ---------------------------------------------------------------- Azure Kinect MKV

def write_azure_mkv(path, frames, pts, calibration=None, mode="NFOV_2X2BINNED", codec="b16g", title="DEPTH"):
    """An MKV laid out as k4arecorder writes it: a video track named DEPTH of 16-bit grey frames
    (V_MS/VFW/FOURCC, fourcc b16g: big-endian 16-bit grey) at 30 fps, the K4A_DEPTH_MODE tag and the
    calibration as the attachment calibration.json. FFmpeg's muxer drops the b16g tag of raw video, so
    it is written into the BITMAPINFOHEADER afterwards (same size, nothing else moves). codec 'ffv1':
    a lossless 16-bit grey track instead (another tool's MKV)."""
    av = pytest.importorskip("av")
    h, w = frames[0].shape
    with av.open(str(path), "w", format="matroska", options={"allow_raw_vfw": "1"}) as c:
        s = c.add_stream("rawvideo" if codec == "b16g" else codec, rate=30)
        s.width, s.height = w, h
        s.pix_fmt = "gray16be" if codec == "b16g" else "gray16le"
        if title:
            s.metadata["title"] = title
        if calibration is not None:
            if not hasattr(c, "add_attachment"):
                pytest.skip("this PyAV cannot write attachments (PyAV >= 14 can)")
            c.add_attachment("calibration.json", "application/octet-stream", json.dumps(calibration).encode())
        if mode:
            c.metadata["K4A_DEPTH_MODE"] = mode
        for f, t in zip(frames, pts):
            vf = av.VideoFrame.from_ndarray(f, format=s.pix_fmt)
            vf.pts = t
            for p in s.encode(vf):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    if codec == "b16g":
        data = path.read_bytes()
        at = data.find(struct.pack("<Iii", 40, w, -h))          # biSize, biWidth, biHeight (top-down)
        assert at > 0
        path.write_bytes(data[:at + 16] + b"b16g" + data[at + 20:])   # biCompression


def test_azure_kinect_mkv(tmp_path):
    frames = depth_frames(4)
    path = tmp_path / "dog.mkv"
    write_azure_mkv(path, frames, [0, 1, 2, 4], azure_calibration(BINNED, "NFOV_2X2BINNED"))   # frame 3 dropped
    src = open_recording(path)
    assert src.cam.width == 320 and src.cam.height == 288 and src.fps == 30.0 and src.distortion is None
    assert np.allclose([src.cam.fx, src.cam.fy, src.cam.cx, src.cam.cy], [252.1, 252.2, 161.3, 170.4], atol=1e-4)
    got = list(src)
    assert [f.frame for f in got] == [0, 1, 2, 4] and src.skipped == []
    assert np.allclose([f.timestamp for f in got], [0, 1 / 30, 2 / 30, 4 / 30], atol=1e-3)   # ms in Matroska
    assert all(f.depth_mm.dtype == np.uint16 and (f.depth_mm == d).all() for f, d in zip(got, frames))
    rec = read_recording(path)
    assert rec.frames.tolist() == [0, 1, 2, 4] and rec.fps == 30.0 and rec.timestamps[3] == pytest.approx(4 / 30, abs=1e-3)


def test_azure_mkv_distortion_and_fallbacks(tmp_path):
    frames = depth_frames(2)
    path = tmp_path / "lens.mkv"
    calib = azure_calibration(BINNED, "NFOV_2X2BINNED", k=(0.3, -0.1, 0.0, 0.5, -0.05, 0.0), p1=1e-4, p2=2e-4)
    write_azure_mkv(path, frames, [0, 1], calib, mode=None)           # no tag: the mode from the frame size
    src = open_recording(path)
    assert src.cam.width == 320 and src.distortion.model == "opencv"
    assert np.allclose(src.distortion.coeffs, [0.3, -0.1, 1e-4, 2e-4, 0.0, 0.5, -0.05, 0.0])
    f = next(iter(src))
    assert f.depth_mm.shape == (288, 320) and (f.depth_mm[144, 160] == frames[0][144, 160])   # the centre stays
    bare = tmp_path / "bare.mkv"                                       # another tool: FFV1, no name, no calibration
    write_azure_mkv(bare, frames, [0, 1], None, mode=None, codec="ffv1", title=None)
    with pytest.raises(InputError, match="no calibration.json.*--intrinsics"):
        open_recording(bare)
    (tmp_path / "cam.json").write_text(json.dumps(dict(width=320, height=288, fx=250, fy=250, cx=160, cy=144)))
    rec = read_recording(bare, tmp_path / "cam.json")
    assert rec.frames.tolist() == [0, 1] and (rec.depth_mm == np.stack(frames)).all()
    (tmp_path / "junk.mkv").write_bytes(b"\x1a\x45\xdf\xa3 not really")
    with pytest.raises(InputError, match="not a readable MKV"):
        open_recording(tmp_path / "junk.mkv")


# ---------------------------------------------------------------- RealSense .bag

def write_realsense_bag(path, frames, units=0.001, seqs=None, info=True, fps=30):
    """A bag laid out as the RealSense SDK records one: Depth_0 image/data (16UC1), its camera_info,
    its StreamInfo (realsense_msgs) and the sensor's Depth Units option."""
    pytest.importorskip("rosbags")
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg("uint32 fps\nstring encoding\nbool is_recommended", "realsense_msgs/msg/StreamInfo"))
    T = ts.types
    h, w = frames[0].shape
    dev = "/device_0/sensor_0"
    stamp = lambda k: T["builtin_interfaces/msg/Time"](sec=1700000000 + k // fps, nanosec=int((k % fps) * 1e9 / fps))
    header = lambda k, seq: T["std_msgs/msg/Header"](seq=seq, stamp=stamp(k), frame_id="depth")
    with Writer(path) as bag:
        def put(topic, msgtype, msg, k=0):
            conn = put.conns.get(topic) or bag.add_connection(topic, msgtype, typestore=ts)
            put.conns[topic] = conn
            bag.write(conn, 1_700_000_000_000_000_000 + k * 33_000_000, ts.serialize_ros1(msg, msgtype))
        put.conns = {}
        put(f"{dev}/option/Depth Units/value", "std_msgs/msg/Float32", T["std_msgs/msg/Float32"](data=units))
        put(f"{dev}/Depth_0/info", "realsense_msgs/msg/StreamInfo",
            T["realsense_msgs/msg/StreamInfo"](fps=fps, encoding="16UC1", is_recommended=True))
        if info:
            roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
            K = np.array([SMALL.fx, 0, SMALL.cx, 0, SMALL.fy, SMALL.cy, 0, 0, 1.0])
            P = np.array([SMALL.fx, 0, SMALL.cx, 0, 0, SMALL.fy, SMALL.cy, 0, 0, 0, 1.0, 0])
            put(f"{dev}/Depth_0/info/camera_info", "sensor_msgs/msg/CameraInfo", T["sensor_msgs/msg/CameraInfo"](
                header=header(0, 0), height=h, width=w, distortion_model="Brown Conrady", D=np.zeros(5),
                K=K, R=np.eye(3).reshape(-1), P=P, binning_x=0, binning_y=0, roi=roi))
        for k, d in enumerate(frames):
            seq = k + 100 if seqs is None else seqs[k]
            put(f"{dev}/Depth_0/image/data", "sensor_msgs/msg/Image", T["sensor_msgs/msg/Image"](
                header=header(k, seq), height=h, width=w, encoding="16UC1", is_bigendian=0, step=2 * w,
                data=np.frombuffer(d.astype("<u2").tobytes(), np.uint8)), k)


def test_realsense_bag(tmp_path):
    frames = depth_frames(3, (48, 64))
    path = tmp_path / "dog.bag"
    write_realsense_bag(path, [d * 10 for d in frames], units=0.0001)    # a D405: units of 0.1 mm
    src = open_recording(path)
    assert src.cam == SMALL and src.distortion is None               # Brown Conrady, all 0: pinhole
    assert len(src) == 3 and src.fps == 30.0 and src.depth_scale == 0.0001
    got = list(src)
    assert [f.frame for f in got] == [100, 101, 102]                 # header.seq: the frame counter
    assert got[1].timestamp == pytest.approx(1700000000 + 1 / 30)
    assert all((f.depth_mm == d).all() for f, d in zip(got, frames))
    # no seq numbers (0): numbered in order; an explicit depth scale wins over the bag's
    write_realsense_bag(tmp_path / "b.bag", frames, seqs=[0, 0, 0])
    rec = read_recording(tmp_path / "b.bag", depth_scale=0.001)
    assert rec.frames.tolist() == [0, 1, 2] and (rec.depth_mm == np.stack(frames)).all()


def test_bag_without_camera_info_or_depth(tmp_path):
    frames = depth_frames(1, (48, 64))
    write_realsense_bag(tmp_path / "a.bag", frames, info=False)
    with pytest.raises(InputError, match="no camera_info.*--intrinsics"):
        open_recording(tmp_path / "a.bag")
    with pytest.raises(InputError, match="no depth image topic"):
        open_recording(tmp_path / "a.bag", camera="Depth_1")
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\nnonsense")
    with pytest.raises(InputError, match="not a readable ROS1 bag"):
        open_recording(tmp_path / "junk.bag")


def test_missing_packages_name_the_install(monkeypatch, tmp_path):
    import builtins
    real = builtins.__import__

    def no_av(name, *a, **k):
        if name.split(".")[0] in ("av", "rosbags"):
            raise ImportError(name)
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_av)
    import importlib
    monkeypatch.setattr(importlib, "import_module", lambda name: no_av(name))
    for name in ("x.mkv", "x.bag"):
        (tmp_path / name).write_bytes(b"")
        with pytest.raises(InputError, match=r"pip install 'rgbddog\[sensors\]'"):
            open_recording(tmp_path / name)
