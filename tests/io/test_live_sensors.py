"""Live sources (issue 18): the Azure Kinect and RealSense readers against fakes of the small part of pyk4a
and pyrealsense2 they use (no hardware here), the replay of a recording and its real-time pacing."""
import sys
import types

import numpy as np
import pytest

from rgbddog.errors import InputError
from rgbddog.io.recording import recording_fps
from rgbddog.io.live_sensors import azure_frames, paced, realsense_frames, replay


# ---------------------------------------------------------------- a fake pyk4a

def fake_pyk4a(timestamps_us, distortion=(0.0,) * 8, fail_after=None):
    """pyk4a as the reader uses it: Config, the enums, PyK4A(start, stop, calibration, get_capture)."""
    m = types.ModuleType("pyk4a")
    m.ColorResolution = types.SimpleNamespace(OFF=0)
    m.DepthMode = types.SimpleNamespace(NFOV_2X2BINNED=1, NFOV_UNBINNED=2, WFOV_2X2BINNED=3, WFOV_UNBINNED=4)
    m.FPS = types.SimpleNamespace(FPS_5=0, FPS_15=1, FPS_30=2)
    m.CalibrationType = types.SimpleNamespace(DEPTH=0, COLOR=1)

    class K4ATimeoutException(Exception):
        pass
    m.K4ATimeoutException = K4ATimeoutException

    class Config:
        def __init__(self, **kw):
            self.__dict__.update(kw)
    m.Config = Config

    class Calibration:
        def get_camera_matrix(self, which):
            assert which == m.CalibrationType.DEPTH
            return np.array([[504.0, 0, 320.0], [0, 504.0, 288.0], [0, 0, 1]])

        def get_distortion_coefficients(self, which):
            return np.array(distortion)

    class PyK4A:
        def __init__(self, config=None, device_id=0):
            self.config, self.started, self.stopped, self.n = config, False, 0, 0
            m.last = self

        def start(self):
            self.started = True

        def stop(self):
            self.stopped += 1

        @property
        def calibration(self):
            return Calibration()

        def get_capture(self, timeout=-1):
            if self.n >= len(timestamps_us) or (fail_after is not None and self.n >= fail_after):
                raise K4ATimeoutException()
            t = timestamps_us[self.n]
            self.n += 1
            depth = np.full((576, 640), 1500 + self.n, np.uint16)
            return types.SimpleNamespace(depth=depth, depth_timestamp_usec=t)
    m.PyK4A = PyK4A
    return m


def test_azure_frames_numbers_from_device_timestamps_and_reports_lost_frames(monkeypatch):
    us = [1_000_000, 1_033_333, 1_066_667, 1_166_667]            # 30 fps; frames 3 and 4 never came
    monkeypatch.setitem(sys.modules, "pyk4a", fake_pyk4a(us))
    src = azure_frames("NFOV_UNBINNED", 30, stop=lambda: sys.modules["pyk4a"].last.n >= len(us))
    cam = src.cam
    assert (cam.width, cam.height, cam.fx, cam.cx) == (640, 576, 504.0, 320.0) and src.fps == 30 and src.realtime
    dev = sys.modules["pyk4a"].last
    assert dev.config.depth_mode == 2 and dev.config.camera_fps == 2 and dev.config.color_resolution == 0
    items = list(src.frames)
    assert [it[0] for it in items] == [0, 1, 2, 3, 4, 5]
    assert [it[1] is None for it in items] == [False, False, False, True, True, False]     # lost: depth None
    assert items[0][1].dtype == np.uint16 and items[0][1][0, 0] == 1501 and items[0][2] is None
    assert all(isinstance(it[3], float) for it in items)
    assert dev.stopped == 1                                         # released when the frames end


def test_azure_frames_undistorts_with_the_calibration(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyk4a", fake_pyk4a([0, 33_333], distortion=(0.3, -0.1, 0, 0, 0, 0, 0, 0)))
    frames = azure_frames(stop=lambda: sys.modules["pyk4a"].last.n >= 2).frames
    depth = next(frames)[1]
    assert depth.shape == (576, 640) and depth[288, 320] == 1501   # the centre stays, some corners have no ray
    assert (depth == 0).any() and (depth[depth > 0] == 1501).all()
    frames.close()


def test_azure_frames_timeout_and_bad_options_are_one_line_errors(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyk4a", fake_pyk4a([0], fail_after=1))
    src = azure_frames()
    next(src.frames)
    with pytest.raises(InputError, match="no frame from the Azure Kinect"):
        next(src.frames)
    assert sys.modules["pyk4a"].last.stopped == 1
    with pytest.raises(InputError, match="depth mode"):
        azure_frames("PASSIVE_IR")
    with pytest.raises(InputError, match="WFOV_UNBINNED: 5 or 15"):
        azure_frames("WFOV_UNBINNED", 30)


def test_missing_libraries_name_the_extra(monkeypatch):
    for name, open_ in (("pyk4a", azure_frames), ("pyrealsense2", realsense_frames)):
        monkeypatch.setitem(sys.modules, name, None)            # import fails as if not installed
        with pytest.raises(InputError, match=r"pip install 'rgbddog\[live\]'"):
            open_()


# ---------------------------------------------------------------- a fake pyrealsense2

def fake_rs(numbers, scale=0.0001, coeffs=(0.0,) * 5):
    """pyrealsense2 as the reader uses it: pipeline, config, stream/format, the profile's depth scale and
    intrinsics, wait_for_frames -> get_depth_frame."""
    m = types.ModuleType("pyrealsense2")
    m.stream = types.SimpleNamespace(depth="depth")
    m.format = types.SimpleNamespace(z16="z16")

    class config:
        def __init__(self):
            self.streams, self.device = [], None
            m.cfg = self

        def enable_stream(self, *args):
            self.streams.append(args)

        def enable_device(self, serial):
            self.device = serial
    m.config = config

    intr = types.SimpleNamespace(width=848, height=480, fx=425.0, fy=425.0, ppx=424.0, ppy=240.0,
                                 model="distortion.brown_conrady", coeffs=list(coeffs))
    profile = types.SimpleNamespace(
        get_device=lambda: types.SimpleNamespace(first_depth_sensor=lambda: types.SimpleNamespace(
            get_depth_scale=lambda: scale)),
        get_stream=lambda s: types.SimpleNamespace(as_video_stream_profile=lambda: types.SimpleNamespace(
            get_intrinsics=lambda: intr)))

    class pipeline:
        def __init__(self):
            self.n, self.stopped = 0, 0
            m.pipe = self

        def start(self, cfg):
            return profile

        def stop(self):
            self.stopped += 1

        def wait_for_frames(self, timeout_ms=5000):
            if self.n >= len(numbers):
                raise RuntimeError("Frame didn't arrive within 5000")
            num = numbers[self.n]
            self.n += 1
            data = np.full((480, 848), 20000, np.uint16)          # 2 m in 0.1 mm units
            frame = types.SimpleNamespace(get_data=lambda: data, get_frame_number=lambda: num,
)
            return types.SimpleNamespace(get_depth_frame=lambda: frame)
    m.pipeline = pipeline
    return m


def test_realsense_frames_scale_intrinsics_and_frame_counter(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", fake_rs([10, 11, 13]))
    src = realsense_frames(848, 480, 30, serial="123", stop=lambda: sys.modules["pyrealsense2"].pipe.n >= 3)
    assert (src.cam.width, src.cam.height, src.cam.fx, src.cam.cx, src.cam.cy) == (848, 480, 425.0, 424.0, 240.0)
    assert sys.modules["pyrealsense2"].cfg.streams == [("depth", 848, 480, "z16", 30)]
    assert sys.modules["pyrealsense2"].cfg.device == "123"
    items = list(src.frames)
    assert [it[0] for it in items] == [10, 11, 12, 13] and items[2][1] is None     # 12 lost at the source
    assert items[0][1].dtype == np.uint16 and items[0][1][0, 0] == 2000            # 0.1 mm units -> mm
    assert sys.modules["pyrealsense2"].pipe.stopped == 1


def test_realsense_timeout_is_a_one_line_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", fake_rs([]))
    src = realsense_frames()
    with pytest.raises(InputError, match="no frame from the RealSense"):
        next(src.frames)


def test_realsense_brown_conrady_coefficients_are_undistorted(monkeypatch):
    m = fake_rs([1], coeffs=(0.1, 0, 0, 0, 0))
    monkeypatch.setitem(sys.modules, "pyrealsense2", m)
    src = realsense_frames(stop=lambda: m.pipe.n >= 1)             # brown_conrady with coefficients
    assert next(src.frames)[1].shape == (480, 848)


# ---------------------------------------------------------------- replay and pacing

class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t

    def sleep(self, dt):
        self.t += dt


def test_paced_delivers_at_the_frame_rate_and_loses_what_is_read_a_frame_late():
    clock = FakeClock()

    def items():
        for k in range(5):
            if k == 3:
                clock.t += 0.25                                  # reading frame 3 took 2.5 periods
            yield k, np.zeros((2, 2), np.uint16), None
    out = list(paced(items(), 10.0, clock, clock.sleep))
    assert [o[0] for o in out] == [0, 1, 2, 3, 4]
    assert np.allclose([o[3] for o in out], [100.0, 100.1, 100.2, 100.3, 100.4])   # arrival = when due
    assert [o[1] is None for o in out] == [False, False, False, True, False]
    with pytest.raises(InputError, match="must be > 0"):
        list(paced(items(), 0.0))


def test_replay_reads_the_recording_at_its_rate_or_as_fast_as_asked(recording):
    src = replay(recording, realtime=False)
    assert src.fps == recording_fps(recording) and not src.realtime             # the recording's own rate
    items = list(src.frames)
    assert len(items) == 8 and all(it[3] is None and it[2] is not None for it in items)
    assert items[0][1].dtype == np.uint16 and items[0][1].shape == (src.cam.height, src.cam.width)
    fast = replay(recording, fps=200.0, masks=False)
    assert fast.realtime and fast.fps == 200.0
    got = list(fast.frames)
    assert [g[0] for g in got] == [it[0] for it in items] and all(g[2] is None for g in got)
    with pytest.raises(InputError, match="must be > 0"):
        replay(recording, fps=-1)
