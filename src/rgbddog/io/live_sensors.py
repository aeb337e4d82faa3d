"""Depth frames as they arrive: a live Azure Kinect (pyk4a), a live RealSense (pyrealsense2), or a
recording replayed at its frame rate (`replay`). Each gives a `LiveSource`, which `pipeline.live` consumes.

A source's `frames` is an iterator of (frame number, depth (H, W) uint16 millimetres, mask (H, W) bool or
None, arrival time s on `time.perf_counter`'s clock); depth None marks a frame the source itself lost (a
gap in the device's frame counter, or a replay that fell a whole frame behind its schedule), counted as
dropped downstream. Depth is undistorted to the pinhole camera `cam` where the lens has distortion
(`camera.undistort_index`, as the recording readers do), so the pipeline sees what it sees for files.

pyk4a and pyrealsense2 are optional (pip install 'rgbddog[live]'), imported when a sensor is opened. The
two sensor readers are written against the libraries' documented APIs and tested with fakes of them
(tests/io/test_live_sensors.py); they have not been run on the hardware (docs/live.md).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from ..camera import AZURE_DEPTH_MODES, Intrinsics, pinhole_camera, remap_index, undistort_index
from ..errors import InputError
from .sensors import depth_to_mm, import_optional

LIVE_EXTRA = "pip install 'rgbddog[live]'"
#: frames per second a replay runs at when neither --fps nor the recording gives one
DEFAULT_REPLAY_FPS = 30.0
#: seconds to wait for a sensor's frame before giving up (both sensors deliver one every 33-200 ms)
FRAME_TIMEOUT_S = 2.0
#: a gap in a device's frame counter longer than this many frames is a restart, not lost frames
MAX_GAP = 300
#: Azure Kinect frame rates (pyk4a FPS names) and the depth modes that allow 30 (WFOV unbinned: 15 at most)
AZURE_FPS = (5, 15, 30)

#: what a source's frames yield: (frame number, depth uint16 mm or None = lost at the source, mask or None,
#: arrival s, perf_counter clock)
LiveItem = tuple


@dataclass
class LiveSource:
    """Frames as they arrive. cam: the pinhole camera of the depth (after undistortion); fps: the frame
    rate they arrive at; frames: an iterator of `LiveItem`s; realtime: frames come on their own clock
    (a sensor, a paced replay: a busy consumer drops them) or as fast as they are asked for (a replay
    with realtime off: nothing is dropped); name: for messages; close(): release the device (also done
    when `frames` finishes or is closed)."""
    cam: Intrinsics
    fps: float
    frames: Iterator
    realtime: bool
    name: str
    close: Callable[[], None] = lambda: None


def _live_import(module: str, sensor: str):
    """The sensor's library, or a one-line InputError naming the extra to install."""
    return import_optional(module, f"a live {sensor}", f"{LIVE_EXTRA} (and the sensor's SDK, docs/live.md)")


def _undistorter(cam: Intrinsics, dist):
    """(H, W) depth -> the same undistorted to the pinhole `cam` (nearest pixel, `camera.undistort_index`)."""
    if dist is None:
        return lambda d: d
    index = undistort_index(cam, dist)
    return lambda d: remap_index(d, index)


def _gap_items(last: int | None, frame: int, arrival: float) -> Iterator[LiveItem]:
    """The frames a device counter skipped between `last` and `frame`: lost at the source."""
    if last is not None and 1 < frame - last <= MAX_GAP:
        for k in range(last + 1, frame):
            yield k, None, None, arrival


# ---------------------------------------------------------------- Azure Kinect (pyk4a)

def azure_frames(depth_mode: str = "NFOV_UNBINNED", fps: int = 30, device_id: int = 0,
                 timeout_s: float = FRAME_TIMEOUT_S, stop: Callable[[], bool] = lambda: False) -> LiveSource:
    """A live Azure Kinect -> LiveSource. depth_mode: NFOV_UNBINNED (640x576, default), NFOV_2X2BINNED,
    WFOV_2X2BINNED or WFOV_UNBINNED (1024x1024, at most 15 fps); fps: 5, 15 or 30. Colour off. Intrinsics
    and lens distortion from the device's factory calibration for that mode
    (`calibration.get_camera_matrix` / `get_distortion_coefficients` of the depth camera); the depth is
    undistorted to that pinhole camera. Frame numbers: round(device timestamp x fps) from the first frame,
    so frames the device dropped leave gaps (reported as lost). stop(): polled between frames."""
    mode = str(depth_mode).upper().removeprefix("K4A_DEPTH_MODE_")
    if mode not in AZURE_DEPTH_MODES or mode == "PASSIVE_IR":
        raise InputError(f"Azure Kinect depth mode '{depth_mode}' is not one of NFOV_UNBINNED, NFOV_2X2BINNED, "
                         "WFOV_2X2BINNED, WFOV_UNBINNED")
    if fps not in AZURE_FPS or (mode == "WFOV_UNBINNED" and fps > 15):
        raise InputError(f"Azure Kinect at {fps} frames/s in {mode}: choose 5, 15 or 30 (WFOV_UNBINNED: 5 or 15)")
    k4a_lib = _live_import("pyk4a", "Azure Kinect")
    config = k4a_lib.Config(color_resolution=k4a_lib.ColorResolution.OFF, depth_mode=getattr(k4a_lib.DepthMode, mode),
                            camera_fps=getattr(k4a_lib.FPS, f"FPS_{fps}"), synchronized_images_only=False)
    device = k4a_lib.PyK4A(config=config, device_id=device_id)
    try:
        device.start()
    except Exception as e:                              # pyk4a raises K4AException with no message
        raise InputError(f"cannot start Azure Kinect {device_id} ({type(e).__name__}: {str(e)[:100]}): is it "
                         "plugged in (USB 3) and free (close k4aviewer)?") from None
    try:
        calib = device.calibration
        K = calib.get_camera_matrix(k4a_lib.CalibrationType.DEPTH)
        D = calib.get_distortion_coefficients(k4a_lib.CalibrationType.DEPTH)
        w, h = AZURE_DEPTH_MODES[mode][2]
        cam, dist = pinhole_camera(w, h, K, "opencv", D, f"Azure Kinect {device_id} calibration ({mode})")
    except BaseException:
        device.stop()
        raise
    undistort = _undistorter(cam, dist)
    stopped = []

    def close():
        if not stopped:
            stopped.append(True)
            device.stop()

    def frames():
        t0, last = None, None
        try:
            while not stop():
                try:
                    capture = device.get_capture(timeout=int(1000 * timeout_s))
                except k4a_lib.K4ATimeoutException:
                    raise InputError(f"no frame from the Azure Kinect in {timeout_s:g} s: check the cable "
                                     "(USB 3) and that no other program uses the device") from None
                arrival = time.perf_counter()
                depth = capture.depth
                if depth is None:                       # a capture with no depth image (IR only): none this time
                    continue
                t = 1e-6 * float(capture.depth_timestamp_usec)
                t0 = t if t0 is None else t0
                frame = max(round((t - t0) * fps), -1 if last is None else last + 1)
                yield from _gap_items(last, frame, arrival)
                last = frame
                yield frame, undistort(depth_to_mm(np.array(depth, copy=True), 0.001)), None, arrival
        finally:
            close()
    return LiveSource(cam, float(fps), frames(), True, f"Azure Kinect {device_id} ({mode})", close)


# ---------------------------------------------------------------- RealSense (pyrealsense2)

def realsense_frames(width: int = 848, height: int = 480, fps: int = 30, serial: str | None = None,
                     depth_scale: float | None = None, timeout_s: float = FRAME_TIMEOUT_S,
                     stop: Callable[[], bool] = lambda: False) -> LiveSource:
    """A live RealSense (D400 series and others with a z16 depth stream) -> LiveSource. width x height at
    fps: a depth profile the camera has (D4xx: 848x480 at 30 is the recommended one; 640x480, 1280x720 at
    up to 30, 480x270 at 90). serial: pick one camera (default: the first). Depth units from the depth
    sensor's depth scale (`get_depth_scale`, 1 mm on most D4xx, 0.1 mm on the D405); intrinsics from the
    depth stream (`get_intrinsics`: fx, fy, ppx, ppy, model, coeffs). Frame numbers: the device's frame
    counter (gaps are reported as lost). depth_scale: metres per unit instead of the device's. stop():
    polled between frames."""
    rs = _live_import("pyrealsense2", "RealSense")
    pipe, cfg = rs.pipeline(), rs.config()
    if serial:
        cfg.enable_device(str(serial))
    cfg.enable_stream(rs.stream.depth, int(width), int(height), rs.format.z16, int(fps))
    try:
        profile = pipe.start(cfg)
    except RuntimeError as e:                           # no device, or a profile it does not have
        raise InputError(f"cannot start the RealSense depth stream {width}x{height} at {fps} frames/s "
                         f"({str(e)[:120]}): is it plugged in (USB 3), and does it have this profile?") from None
    try:
        scale = float(depth_scale or profile.get_device().first_depth_sensor().get_depth_scale())
        intr = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
        K = [intr.fx, 0.0, intr.ppx, 0.0, intr.fy, intr.ppy, 0.0, 0.0, 1.0]
        model = str(intr.model).rsplit(".", 1)[-1]       # distortion.brown_conrady -> brown_conrady
        cam, dist = pinhole_camera(intr.width, intr.height, K, model, list(intr.coeffs), "RealSense depth stream")
    except BaseException:
        pipe.stop()
        raise
    if not 0 < scale <= 0.01:
        pipe.stop()
        raise InputError(f"the RealSense reports a depth scale of {scale} m per unit: expected 0.0001-0.001")
    undistort = _undistorter(cam, dist)
    stopped = []

    def close():
        if not stopped:
            stopped.append(True)
            pipe.stop()

    def frames():
        last = None
        try:
            while not stop():
                try:
                    frameset = pipe.wait_for_frames(int(1000 * timeout_s))
                except RuntimeError:
                    raise InputError(f"no frame from the RealSense in {timeout_s:g} s: check the cable (USB 3) "
                                     "and that no other program uses the camera") from None
                arrival = time.perf_counter()
                d = frameset.get_depth_frame()
                if not d:
                    continue
                frame = int(d.get_frame_number())
                if last is not None and frame <= last:
                    frame = last + 1
                yield from _gap_items(last, frame, arrival)
                last = frame
                raw = np.array(np.asanyarray(d.get_data()), copy=True)   # the SDK reuses the frame's memory
                yield frame, undistort(depth_to_mm(raw, scale)), None, arrival
        finally:
            close()
    return LiveSource(cam, float(fps), frames(), True, "RealSense" + (f" {serial}" if serial else ""), close)


# ---------------------------------------------------------------- replay

def paced(items, fps: float, clock: Callable[[], float] = time.perf_counter,
          sleep: Callable[[float], None] = time.sleep) -> Iterator[LiveItem]:
    """(frame, depth, mask) items -> LiveItems delivered at `fps` in real time, as a sensor would: item k
    is due at t0 + k / fps (t0: when the first one is read) and arrives then (its arrival time is the
    due time, so a late read counts in the latency); an item read more than one frame period after it
    was due is lost (a sensor would have replaced it), yielded with depth None."""
    if not (fps > 0):
        raise InputError(f"replay frame rate {fps} must be > 0 frames/s")
    period, t0 = 1.0 / fps, None
    for k, (frame, depth, mask) in enumerate(items):
        now = clock()
        t0 = now if t0 is None else t0
        due = t0 + k * period
        if now > due + period:
            yield frame, None, None, due
            continue
        if now < due:
            sleep(due - now)
        yield frame, depth, mask, due


def replay(path, fps: float | None = None, realtime: bool = True, intrinsics=None, depth_scale=None,
           camera: str | None = None, masks: bool = True) -> LiveSource:
    """A recording (anything `io.recording.open_recording` reads: a folder of depth PNGs, an .mkv, a
    .bag) -> LiveSource replaying it: at `fps` (default the recording's, else 30) in real time (`paced`),
    or with realtime False as fast as the consumer takes the frames (offline use: none dropped).
    masks: pass the recording's mask files on (False: the live pipeline segments every frame)."""
    from .recording import open_recording
    src = open_recording(path, intrinsics, depth_scale, camera)
    rate = float(fps) if fps is not None else (src.fps or DEFAULT_REPLAY_FPS)
    if not (rate > 0):
        raise InputError(f"--fps {fps} must be > 0 frames/s")
    items = ((f.frame, f.depth_mm, f.mask if masks else None) for f in src)
    if realtime:
        frames = paced(items, rate)
    else:
        frames = ((fr, d, m, None) for fr, d, m in items)     # arrival: when the consumer takes it
    return LiveSource(src.cam, rate, frames, realtime, f"replay of '{path}'", lambda: None)
