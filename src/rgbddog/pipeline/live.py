"""`live`: depth frames as they arrive -> the dog's joints per frame, with bounded latency and memory.

    from rgbddog.io.live_sensors import replay           # or azure_frames(), realsense_frames()
    for j in live(replay("out/demo/recording", fps=30)):
        print(j.frame, j.latency_s, j.dropped, j.joints_cam[0])

Per frame, causally (nothing waits for later frames): the dog's mask (a given mask wins, else the
`segment.Segmenter`, which tracks the dog frame to frame) -> the network, one pass (no flip, no zooms,
batch 1: `net.infer.predict_frames`) -> an optional causal `refiner` -> the plausibility checks
(`pipeline.checks`; the bone check against the median bones of the last clear frames) -> a `LiveJoints`.

Real time: a reader thread takes frames from the source at the source's pace into a one-frame mailbox
(`Latest`); the newest frame wins, so when the pipeline is busy the older frame is DROPPED and counted,
never queued: memory stays at one frame and the latency at about one frame's processing. A source that
is not real time (a replay with realtime off) waits for the pipeline instead: nothing is dropped.

Frames: OpenCV camera axes (x right, y down, z forward), metres; pixels (u, v), (0, 0) the centre of the
top-left pixel. Depth: uint16 millimetres or float metres, 0 = no reading. Times: seconds on
`time.perf_counter`'s clock. The limits and the measured figures: docs/live.md.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..body.skeleton import NUM_JOINTS, bone_lengths
from ..camera import Intrinsics, load_camera, project
from ..errors import InputError
from ..io.recording import depth_metres
from ..net.config import DEFAULT_DECODER
from .checks import MIN_MASK_PIXELS, depth_reasons, joint_checks, touches_edge
from .config import SEGMENT_METHODS

#: the clear frames (depth on the dog, not truncated) whose median bones the bone check compares with:
#: the last 10 s at 30 frames/s; none before MIN_BONE_FRAMES of them
BONE_FRAMES, MIN_BONE_FRAMES = 300, 10
#: background / auto segmentation: frames collected (segmented by continuity meanwhile) before the
#: background model is built from them (segment.Segmenter.prepare); about 2 s at 30 frames/s
BACKGROUND_FRAMES = 60
#: seconds the pipeline waits for the reader thread to stop when the consumer stops early
JOIN_S = 2.0
#: torch intra-op threads for the network: one frame at a time (batch 1) beside the reader thread, more
#: threads wait on each other, and on a busy CPU they collapse (measured on a shared 2-core machine:
#: 45 ms a frame with 1 thread, 250 ms to 6 s with 2; docs/live.md)
TORCH_THREADS = 1


@dataclass(frozen=True)
class LiveJoints:
    """One frame's result. frame: its number; arrival_s: when it arrived (perf_counter s); latency_s:
    arrival -> these joints (s); joints_cam (43, 3) m camera frame, joints2d (43, 2) pixels, scores (43,)
    the network's map peaks (about 1 = confident): NaN when skipped; mask_area: dog pixels (0 when no
    dog); flagged: "" or the reasons to distrust it ("; "-joined, `pipeline.checks`); skipped: "" or why
    it has no joints (no dog found, no depth on it); dropped: frames dropped so far, before this one
    (the pipeline was busy, or the source lost them)."""
    frame: int
    arrival_s: float
    latency_s: float
    joints_cam: np.ndarray
    joints2d: np.ndarray
    scores: np.ndarray
    mask_area: int
    flagged: str
    skipped: str
    dropped: int

    @property
    def ok(self) -> bool:
        """Whether the frame has joints."""
        return not self.skipped


# ---------------------------------------------------------------- the one-frame mailbox

class _Closed(Exception):
    pass


class Latest:
    """A one-item mailbox between a producer thread and a consumer. put(item): with `drop` the new item
    replaces an unread one (counted in `dropped`), else put waits until the consumer took it. get(): the
    item, waiting for one; raises the producer's error, or _Closed, once it is closed and empty."""

    def __init__(self, drop: bool = True):
        self.drop, self.dropped = drop, 0
        self._cond = threading.Condition()
        self._item, self._full, self._closed, self._error = None, False, False, None

    def put(self, item) -> None:
        with self._cond:
            if not self.drop:
                while self._full and not self._closed:
                    self._cond.wait()
            if self._closed:
                return
            if self._full:
                self.dropped += 1
            self._item, self._full = item, True
            self._cond.notify_all()

    def lost(self, n: int = 1) -> None:
        """Count frames the source lost before they reached the mailbox."""
        with self._cond:
            self.dropped += n

    def close(self, error: BaseException | None = None) -> None:
        with self._cond:
            self._closed, self._error = True, self._error or error
            self._cond.notify_all()

    def get(self):
        with self._cond:
            while not self._full and not self._closed:
                self._cond.wait()
            if self._full:
                item, self._item, self._full = self._item, None, False
                self._cond.notify_all()
                return item
            if self._error is not None:
                raise self._error
            raise _Closed


def _read(frames, box: Latest, stop: threading.Event, clock) -> None:
    """The reader thread: every item of `frames` into the mailbox, stamped on arrival where the source
    did not stamp it; depth None (lost at the source) is counted as dropped. Errors go to the consumer."""
    error = None
    try:
        for frame, depth, mask, arrival in frames:
            if stop.is_set():
                break
            if depth is None:
                box.lost()
                continue
            box.put((int(frame), depth, mask, clock() if arrival is None else float(arrival)))
    except BaseException as e:                           # noqa: BLE001 - handed to the consumer, raised there
        error = e
    finally:
        close = getattr(frames, "close", None)            # a generator: its finally releases the device
        if close is not None:
            try:
                close()
            except Exception:                            # noqa: BLE001 - the device is going away anyway
                pass
        box.close(error)


# ---------------------------------------------------------------- one frame

class LivePipeline:
    """The per-frame work of `live`, without threads: `step(frame, depth, mask, arrival)` -> LiveJoints.
    Keeps the segmenter's tracking, the recent clear frames' bones and the refiner's state; frames must
    come in order."""

    def __init__(self, cam: Intrinsics, model=None, segment: str = "continuity", refiner=None, device: str = "auto",
                 decoder: str = DEFAULT_DECODER, side_check: bool = True, clock=time.perf_counter,
                 threads: int | None = TORCH_THREADS):
        import torch
        from ..net.infer import predict_maps, resolve_device
        from ..net.model import load_model
        from ..segment import Segmenter
        from ..shipped import network_path
        if segment not in SEGMENT_METHODS:
            raise InputError(f"unknown segmentation '{segment}'; choose from {', '.join(SEGMENT_METHODS)}")
        if refiner is not None and not callable(getattr(refiner, "step", None)):
            raise InputError("refiner must have a step(joints_cam, scores) -> joints_cam method")
        if threads is not None:
            if not (isinstance(threads, int) and threads >= 1):
                raise InputError(f"threads {threads!r} must be 1 or more (or None: torch's own setting)")
            torch.set_num_threads(threads)               # process-wide: the session is the process's work
        self.cam, self.segment, self.refiner, self.clock = cam, segment, refiner, clock
        self.device, self.decoder, self.side_check = resolve_device(device), decoder, side_check
        net = model if model is not None and not isinstance(model, (str, Path)) else load_model(model or network_path())
        self.net = net.to(self.device).eval()
        # a first pass allocates torch's buffers (~10x a frame's time): done here, not on the first frame
        c = self.net.cfg
        predict_maps(self.net, np.zeros((1, c.in_channels, c.input_size, c.input_size), np.float32), self.device)
        # background and auto need a background model: continuity until BACKGROUND_FRAMES were seen
        self.seg = Segmenter(cam, "continuity" if segment in ("auto", "background") else segment)
        self.background = [] if segment in ("auto", "background") else None
        self.bones = deque(maxlen=BONE_FRAMES)

    def _mask(self, depth_m: np.ndarray, given) -> tuple[np.ndarray | None, str]:
        """The dog's mask (a given one wins, else the segmenter) -> (mask, "") or (None, why not)."""
        from ..segment import dog_mask
        if given is None and self.background is not None:
            self.background.append(np.round(depth_m * 1000.0).astype(np.uint16))   # mm: a quarter of metres' memory
            if len(self.background) == BACKGROUND_FRAMES:
                from ..segment import Segmenter
                seg = Segmenter(self.cam, self.segment).prepare([depth_metres(d) for d in self.background])
                if seg.resolved != "continuity":          # a background was built: use it, else keep tracking
                    self.seg = seg
                self.background = None
        try:
            m = dog_mask(depth_m, self.cam, given, self.seg if given is None else None)
        except InputError as e:
            return None, str(e)
        area = int(m.sum())
        if area == 0:
            return None, "empty mask: no dog pixels"
        if area < MIN_MASK_PIXELS:
            return None, f"mask of {area} pixels: too small to be a dog (at least {MIN_MASK_PIXELS})"
        return m, ""

    def _dog_bones(self) -> np.ndarray | None:
        return np.nanmedian(np.stack(self.bones), axis=0) if len(self.bones) >= MIN_BONE_FRAMES else None

    def step(self, frame: int, depth, mask=None, arrival: float | None = None, dropped: int = 0) -> LiveJoints:
        """One frame: depth (H, W) uint16 mm or float m, an optional given (H, W) bool mask, its arrival
        time (perf_counter s; default now) -> LiveJoints (latency measured to when the joints are ready)."""
        from ..net.infer import predict_frames
        arrival = self.clock() if arrival is None else arrival
        depth = np.asarray(depth)
        if depth.shape != (self.cam.height, self.cam.width):
            raise InputError(f"depth frame {frame} is {depth.shape[-1]}x{depth.shape[0]} but the camera is "
                             f"{self.cam.width}x{self.cam.height}: pass the sensor's intrinsics")
        depth_m = depth_metres(depth)
        nan = np.full((NUM_JOINTS, 3), np.nan)

        def skipped(reason: str, area: int = 0) -> LiveJoints:
            return LiveJoints(int(frame), arrival, self.clock() - arrival, nan, nan[:, :2].copy(), nan[:, 0].copy(),
                              area, "", reason, dropped)
        m, reason = self._mask(depth_m, None if mask is None else np.asarray(mask, dtype=bool))
        if m is None:
            return skipped(reason)
        out = predict_frames(self.net, self.cam, np.array([frame]), lambda i: depth_m, [m], self.decoder, 1,
                             self.device, False, (1.0,), self.side_check)
        if not len(out.frames):
            return skipped(out.skipped[0][1] if out.skipped else "the network could not use the frame", int(m.sum()))
        joints, uv, scores = out.joints_cam[0], out.uv[0], out.score[0]
        if self.refiner is not None:
            joints = np.asarray(self.refiner.step(joints, scores), dtype=np.float64).reshape(NUM_JOINTS, 3)
            uv = project(joints, self.cam)
        checks, truncated = depth_reasons(depth_m, m), touches_edge(m)
        reasons = joint_checks(self.cam, [checks], np.array([truncated]), joints[None], uv[None], self._dog_bones())[0]
        if not checks and not truncated and np.isfinite(joints).all():
            self.bones.append(bone_lengths(joints[None])[0])
        return LiveJoints(int(frame), arrival, self.clock() - arrival, joints, uv, scores, int(out.mask_area[0]),
                          "; ".join(reasons), "", dropped)


# ---------------------------------------------------------------- the stream

def live(frames, cam=None, *, model=None, segment: str = "continuity", refiner=None, device: str = "auto",
         decoder: str = DEFAULT_DECODER, side_check: bool = True, realtime: bool | None = None,
         clock=time.perf_counter, threads: int | None = TORCH_THREADS):
    """Depth frames as they arrive -> a generator of `LiveJoints`, one per frame processed (module doc).

    frames: a `io.live_sensors.LiveSource` (cam, realtime and the frames from it), or any iterable of
    (frame number, depth (H, W) uint16 mm or float m, mask (H, W) bool or None, arrival s on
    perf_counter's clock or None = when read; depth None = a frame the source lost). cam: the depth
    camera (an Intrinsics, a camera file or a sensor name; from the LiveSource when None). model: the
    network (path or loaded; default the shipped one). segment: continuity (default; tracks the dog),
    floor, or auto / background (continuity for the first BACKGROUND_FRAMES frames, then a background
    model built from them). refiner: an object with step(joints_cam (43, 3), scores (43,)) -> joints_cam,
    called on each frame with joints, in order. realtime: drop frames while busy (newest wins; default:
    the LiveSource's, else True) or make the source wait (False: every frame processed). threads: torch's
    intra-op threads, set process-wide (default TORCH_THREADS = 1; None leaves torch's setting). Stopping
    the iteration (break, close()) stops the reader thread and releases the source."""
    source = frames if hasattr(frames, "frames") and hasattr(frames, "cam") else None
    if source is not None:
        cam = source.cam if cam is None else cam
        realtime = source.realtime if realtime is None else realtime
        frames = source.frames
    if cam is None:
        raise InputError("live needs the depth camera: pass cam (intrinsics, a camera file or a sensor name)")
    cam = cam if isinstance(cam, Intrinsics) else load_camera(cam)
    pipe = LivePipeline(cam, model, segment, refiner, device, decoder, side_check, clock, threads)   # load, warm up
    return LiveStream(pipe, frames, True if realtime is None else bool(realtime), clock,
                      source.close if source is not None else None)


class LiveStream:
    """What `live` returns: an iterator of LiveJoints; `dropped` counts the frames dropped so far
    (including after the last one yielded); close() stops the reader thread and releases the source (also
    at the end of the frames, and when the iteration is left by an exception or break in a for loop)."""

    def __init__(self, pipe: LivePipeline, frames, realtime: bool, clock, release):
        self.pipe, self.realtime = pipe, realtime
        self._box, self._stop = Latest(drop=realtime), threading.Event()
        self._frames, self._clock, self._release = frames, clock, release
        self._gen, self._started = self._run(), False

    @property
    def dropped(self) -> int:
        return self._box.dropped

    def __iter__(self):
        return self

    def __next__(self) -> LiveJoints:
        self._started = True
        return next(self._gen)

    def close(self) -> None:
        self._gen.close()
        if not self._started and self._release is not None:   # never read: the source is still open
            self._release()

    def _run(self):
        reader = threading.Thread(target=_read, args=(iter(self._frames), self._box, self._stop, self._clock),
                                  name="rgbddog-live-reader", daemon=True)
        reader.start()                                   # on the first next(): frames wait for the consumer
        try:
            while True:
                try:
                    frame, depth, mask, arrival = self._box.get()
                except _Closed:
                    return
                yield self.pipe.step(frame, depth, mask, arrival, self._box.dropped)
        finally:
            self._stop.set()
            self._box.close()
            reader.join(JOIN_S)
            if self._release is not None:
                self._release()


def latency_summary(results, dropped: int | None = None) -> dict:
    """LiveJoints of a session (and the session's final dropped count, default the last frame's) ->
    {frames processed, with_joints, dropped, latency p50/p95/max s, processed frames/s}."""
    results = list(results)
    if not results:
        return {"frames": 0, "with_joints": 0, "dropped": dropped or 0}
    lat = np.array([r.latency_s for r in results])
    span = results[-1].arrival_s + results[-1].latency_s - results[0].arrival_s
    return {"frames": len(results), "with_joints": sum(r.ok for r in results), "dropped": results[-1].dropped if dropped is None else dropped,
            "latency_p50_s": float(np.percentile(lat, 50)), "latency_p95_s": float(np.percentile(lat, 95)),
            "latency_max_s": float(lat.max()), "processed_fps": len(results) / span if span > 0 else float("nan")}


# ---------------------------------------------------------------- writing as it goes

#: what `LiveRecorder` writes into a folder (`rgbddog live --out`)
LIVE_OUTPUT_NAMES = ("joints3d.csv", "joints2d.csv", "timing.csv", "skipped.csv", "flagged.csv")


class LiveRecorder:
    """Append each frame's row to CSVs in `folder` as it comes, flushed per frame, so a session that is
    killed keeps the rows of the frames it finished; memory does not grow with the session's length.
    joints3d.csv and joints2d.csv as `io.joints_csv` writes them (joints3d.csv with a `flagged` column),
    for the frames with joints; timing.csv: frame, arrival_s (from the first frame), latency_ms, dropped
    (so far), status (ok, flagged, skipped) for every frame processed; skipped.csv and flagged.csv:
    frame, reason. Use as a context manager (closes the files)."""

    def __init__(self, folder):
        from ..io.joints_csv import header
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._files = {}
        self._heads = {"joints3d.csv": ",".join(header(["frame"], ("x", "y", "z", "score")) + ["flagged"]),
                       "joints2d.csv": ",".join(header(["frame", "mask_area"], ("u", "v", "score"))),
                       "timing.csv": "frame,arrival_s,latency_ms,dropped,status",
                       "skipped.csv": "frame,reason", "flagged.csv": "frame,reason"}
        self._t0 = None
        self.rows = 0
        self._write("timing.csv", None)               # always there, even for a session with no frame

    def _write(self, name: str, line: str | None) -> None:
        f = self._files.get(name)
        if f is None:
            f = self._files[name] = open(self.folder / name, "w", encoding="utf-8", newline="\n")
            f.write(self._heads[name] + "\n")
        if line is not None:
            f.write(line + "\n")

    def add(self, j: LiveJoints) -> None:
        self._t0 = j.arrival_s if self._t0 is None else self._t0
        status = "skipped" if j.skipped else "flagged" if j.flagged else "ok"
        if j.ok:
            vals3 = np.concatenate([j.joints_cam, j.scores[:, None]], 1).reshape(-1)
            vals2 = np.concatenate([j.joints2d, j.scores[:, None]], 1).reshape(-1)
            self._write("joints3d.csv", f"{j.frame}," + ",".join(f"{v:.6f}" for v in vals3) + f",{int(bool(j.flagged))}")
            self._write("joints2d.csv", f"{j.frame},{j.mask_area}," + ",".join(f"{v:.3f}" for v in vals2))
        reason = j.skipped or j.flagged
        if reason:
            self._write("skipped.csv" if j.skipped else "flagged.csv", f"{j.frame},\"{reason.replace(chr(34), chr(39))}\"")
        self._write("timing.csv", f"{j.frame},{j.arrival_s - self._t0:.4f},{1000 * j.latency_s:.1f},{j.dropped},{status}")
        for f in self._files.values():
            f.flush()
        self.rows += 1

    def close(self) -> list[str]:
        """Close the files -> their names."""
        for f in self._files.values():
            f.close()
        return sorted(self._files)

    def __enter__(self) -> "LiveRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
