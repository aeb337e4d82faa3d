"""`predict`: depth frames -> 3D joints, refined pose and shape (paper Figs. 2-3, stages 4-5), and
`Prediction.save`, which writes what `rgbddog predict` writes.

Frames: OpenCV camera axes (x right, y down, z forward), metres; pixels (u, v) with (0, 0) the centre
of the top-left pixel. Depth: uint16 millimetres (as in depth PNGs) or float metres, 0 = no reading.

The order: read the frames once (a recording path) -> find the dog (given masks win, else
`segment.dog_mask`) -> the network (`net.infer.predict_frames`) -> optionally the refinement
(`refine.sequence`: shape from the fully visible frames, prior fit, mesh alignment, the guard and the
blend with the network's joints) -> plausibility checks (`pipeline.checks`) -> a `Prediction`. Frames
that cannot be used are skipped with their reason; frames to distrust are flagged with theirs (frames
the refinement cannot fit, or whose fit lost the network's joints, keep the network's joints).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..body.dog import Dog
from ..camera import Intrinsics, load_camera, project
from ..errors import InputError
from ..files import atomic_write, atomic_write_text, output_folder
from ..framestore import FrameStore, block_rows, blocks, release
from ..io.joints_csv import write_joints2d, write_joints3d
from ..io.recording import depth_metres, mask_png, open_recording
from ..refine.config import FIT_MODES
from ..refine.fit import FitResult, bad_frames
from ..refine.shape import sequence_bone_lengths
from .checks import MIN_MASK_PIXELS, joint_checks
from ..segment import dog_mask
from ..shipped import network_path, prior_path, shape_model_path
from .config import PredictConfig, resolve_fps


@dataclass(frozen=True)
class Prediction:
    """One predicted sequence. F = the frames that were used (frame numbers in `frames`).

    joints3d (F, 43, 3) m camera frame: refined where fitted (the fit blended with the network's joints
    where the two agree, `refine.sequence.blend_with_network`), else the network's; joints2d (F, 43, 2)
    their pixels; scores (F, 43) the network's map peaks (about 1 = confident); flagged (F,) frames to
    distrust, with flag_reasons (F,) ("" if none; see below);
    network_joints3d / network_joints2d the network alone; mask_area (F,) dog pixels; skipped
    ((frame, reason), ...) frames not used at all. With a refinement: dog (the fitted shape, a
    body.Dog), shape_coefficients (PCA, None for a given dog) and fit (per-frame pose: local rotations
    quats (F, 43, 4) with the root's body -> camera, translations (F, 43, 3), loss (F,)). The (F, ...)
    arrays are memory-mapped files of `store` (a `framestore.FrameStore`, removed with the Prediction),
    so a long recording's results are on disk, not in memory; np.array(x) copies one in. config.fps is
    the resolved frame rate (never None): what skeleton.bvh, animation.glb and the video use.
    world: the frame skeleton.bvh and animation.glb are written in ("floor", "camera", or "camera (no
    floor found ...)" when config.frame is floor but the depth shows none); cam_to_world: (4, 4) the
    rigid map camera -> that frame (metres), None for the camera frame (the 180-degree turn about x);
    floor: the fitted floor (n (3,), d), n.p + d = 0 in the camera frame, or None. notes: messages about
    the whole sequence (e.g. the shape was not estimated).

    flagged frames are ones to distrust (pipeline.checks, and the refinement's own: not fitted, or the
    fit far from the network's joints, where joints3d holds the network's joints); their reasons are
    joined by "; " in flag_reasons."""
    frames: np.ndarray
    joints3d: np.ndarray
    joints2d: np.ndarray
    scores: np.ndarray
    flagged: np.ndarray
    flag_reasons: tuple
    network_joints3d: np.ndarray
    network_joints2d: np.ndarray
    mask_area: np.ndarray
    skipped: tuple
    cam: Intrinsics
    config: PredictConfig
    dog: Dog | None = None
    shape_coefficients: np.ndarray | None = None
    fit: FitResult | None = None
    source: "Inputs | None" = field(default=None, repr=False, compare=False)   # read again for overlays
    masks: tuple = field(default=(), repr=False, compare=False)                # (F,) PackedMask, the dog's
    store: FrameStore | None = field(default=None, repr=False, compare=False)  # where the arrays live on disk
    world: str = "camera"
    cam_to_world: np.ndarray | None = field(default=None, compare=False)
    floor: tuple | None = field(default=None, compare=False)
    notes: tuple = ()

    @property
    def refined(self) -> bool:
        return self.fit is not None

    def save(self, out_dir, meshes: bool = True, overlays: bool = True, video: str | None = None,
             overwrite: bool = False) -> list[str]:
        """Write what `rgbddog predict` writes (`write`) as one transaction (`files.output_folder`): the
        folder appears whole, with rgbddog.json (what ran) last, or not at all. A non-empty `out_dir` is
        refused unless `overwrite`, which replaces an earlier rgbddog output whole. Returns the names."""
        with output_folder(out_dir, overwrite, self.provenance(), OUTPUT_NAMES) as tmp:
            return self.write(tmp, meshes, overlays, video)

    def provenance(self) -> dict:
        """What rgbddog.json records: the version, the options, the frames used and skipped, the frame."""
        from dataclasses import asdict
        from ..version import __version__
        return {"written_by": f"rgbddog {__version__} predict", "config": asdict(self.config),
                "frames": len(self.frames), "skipped": len(self.skipped), "flagged": int(self.flagged.sum()),
                "refined": self.refined, "world": self.world, "notes": list(self.notes)}

    def write(self, out_dir, meshes: bool = True, overlays: bool = True, video: str | None = None) -> list[str]:
        """Write joints3d.csv, joints2d.csv, mask/NNNNNN.png (the dog masks used: given or segmented; uint8
        255 = dog), overlays/NNNNNN.png, an optional video (.gif or .mp4, relative
        to out_dir) and skipped.csv; with a refinement also joints3d_network.csv, skeleton.bvh and
        animation.glb (y-up, in the frame `world`), frame.json (that frame), meshes/NNNNNN.obj and
        shape.json, into an existing or new folder as it is (each file atomic; `save` is the transaction).
        Returns the names written."""
        from ..viz.overlay import check_video_path
        if video:
            check_video_path(video)
        out = Path(out_dir)
        refined = _save_refinement(self, out, meshes) if self.refined else []
        if self.config.refine == "fast":        # joints3d.csv is the fast refinement's: keep the network's beside it
            write_joints3d(out / "joints3d_network.csv", self.frames, self.network_joints3d, self.scores)
            refined = ["joints3d_network.csv"]
        extra = ({"fit_loss": self.fit.loss} if self.refined else {}) | {"flagged": self.flagged.astype(int)}
        write_joints3d(out / "joints3d.csv", self.frames, self.joints3d, self.scores, extra)
        write_joints2d(out / "joints2d.csv", self.frames, self.joints2d, self.scores, self.mask_area)
        if overlays or video:
            _save_overlays(self, out, overlays, video)
        for fr, m in zip(self.frames, self.masks):        # the masks used: check them, fix them, pass them back
            atomic_write(out / "mask" / f"{int(fr):06d}.png", lambda fh, m=m: fh.write(mask_png(m.unpack())))
        if self.skipped:
            _write_reasons(out / "skipped.csv", self.skipped)
        flags = [(int(fr), r) for fr, f, r in zip(self.frames, self.flagged, self.flag_reasons) if f]
        if flags:
            _write_reasons(out / "flagged.csv", flags)
        return (["joints3d.csv", "joints2d.csv"] + (["mask/"] if self.masks else [])
                + (["overlays/", "contact_sheet.png"] if overlays else [])
                + ([_video_name(video, len(self.frames))] if video else []) + refined + (["flagged.csv"] if flags else [])
                + (["skipped.csv"] if self.skipped else []))


def _video_name(video: str, frames: int) -> str:
    step = gif_step(frames) if video.lower().endswith(".gif") else 1
    return video if step == 1 else f"{video} (one frame in {step}: a GIF holds its frames in memory; an .mp4 has them all)"


def _write_reasons(path: Path, rows) -> None:
    """frame,reason CSV of (frame, reason) pairs (skipped.csv, flagged.csv)."""
    atomic_write_text(path, "frame,reason\n" + "".join(f"{fr},\"{r.replace(chr(34), chr(39))}\"\n" for fr, r in rows))


#: What `write` can put in a folder (and earlier versions did, before rgbddog.json): `save` with overwrite
#: replaces a folder holding only these (plus evaluate's metrics.json); a video's name is the user's.
OUTPUT_NAMES = ("joints3d.csv", "joints2d.csv", "mask", "overlays", "contact_sheet.png", "skipped.csv", "flagged.csv",
                "joints3d_network.csv",
                "skeleton.bvh", "animation.glb", "frame.json", "meshes", "shape.json", "metrics.json",
                "overlay.gif", "overlay.mp4")


def _save_refinement(pred: Prediction, out: Path, meshes: bool) -> list[str]:
    from ..refine.sequence import write_animation_glb, write_meshes, write_skeleton_bvh
    frame_time = 1.0 / pred.config.fps
    write_joints3d(out / "joints3d_network.csv", pred.frames, pred.network_joints3d, pred.scores)
    write_skeleton_bvh(out / "skeleton.bvh", pred.dog, pred.fit, frame_time, pred.cam_to_world, pred.store)
    write_animation_glb(out / "animation.glb", pred.dog, pred.fit, frame_time, pred.cam_to_world, pred.store)
    _save_frame(pred, out)
    n_mesh = write_meshes(out / "meshes", pred.dog, pred.fit, pred.frames) if meshes else 0
    coeffs = pred.shape_coefficients
    atomic_write_text(out / "shape.json", json.dumps({
        "shape": pred.config.shape, "coefficients": None if coeffs is None else [float(c) for c in coeffs],
        "bone_lengths_m": [float(b) for b in pred.dog.bone_lengths]}, indent=1) + "\n")
    return ["joints3d_network.csv", "skeleton.bvh", "animation.glb", "frame.json", "shape.json"] + (
        [f"meshes/ ({n_mesh} OBJ)"] if meshes else [])


def _save_frame(pred: Prediction, out: Path) -> None:
    """frame.json: the frame of skeleton.bvh and animation.glb, its (4, 4) camera -> world map and the floor."""
    from ..refine.sequence import world_transform
    T = world_transform(pred.cam_to_world)
    floor = None if pred.floor is None else {"normal": [float(v) for v in pred.floor[0]], "d_m": float(pred.floor[1])}
    atomic_write_text(out / "frame.json", json.dumps({
        "frame": pred.world, "cam_to_world": np.asarray(T).tolist(), "floor_plane_camera": floor}, indent=1) + "\n")


def _world(cfg: PredictConfig, cam: Intrinsics, floor, roots: np.ndarray) -> dict:
    """The frame of the BVH and glTF: floor, a `segment.SpreadSample` of (depth m, dog mask or None) pairs,
    roots (F, 3) the dog's root per frame (camera, m) -> Prediction's world, cam_to_world and floor."""
    if cfg.frame == "camera":
        return {}
    from ..segment.ground import floor_frame, floor_plane
    plane = floor_plane([d for d, _ in floor.items], [m for _, m in floor.items], cam) if floor.items else None
    ok = np.isfinite(roots).all(1)
    if plane is None or not ok.any():
        return {"world": "camera (no floor found in the depth; the camera frame turned 180 degrees about x)"}
    root = roots[ok].mean(0)
    if root @ plane[0] + plane[1] <= 0:
        return {"world": "camera (the fitted plane is not under the dog; the camera frame turned 180 degrees about x)"}
    return {"world": "floor", "cam_to_world": floor_frame(*plane, root), "floor": plane}


def _depth_frames(pred: Prediction):
    """(position in pred.frames, (H, W) depth in metres) of each predicted frame, read again from the source."""
    pos = {int(fr): k for k, fr in enumerate(pred.frames)}
    for frames, depth, _ in pred.source.chunks(CHUNK, masks=False):
        for j, fr in enumerate(frames):
            if int(fr) in pos:
                yield pos[int(fr)], depth_metres(depth[j])


#: a GIF's writer (Pillow) holds every frame until the end: a longer sequence's GIF takes every k-th frame
#: (a preview at the real speed); an .mp4 is streamed and has them all
GIF_MAX_FRAMES = 600


def gif_step(frames: int) -> int:
    """k: a GIF of `frames` frames takes every k-th one (1 up to GIF_MAX_FRAMES)."""
    return max(1, -(-frames // GIF_MAX_FRAMES))


def _save_overlays(pred: Prediction, out: Path, overlays: bool, video: str | None) -> None:
    from ..viz.overlay import contact_sheet, overlay_panel, sheet_frames, write_video
    if pred.source is None:
        raise InputError("this Prediction has no depth to draw on (made without a source): pass overlays=False")
    on_sheet, sheet = set(sheet_frames(len(pred.frames))), []

    def images():                  # each overlay drawn once, for the PNGs, the contact sheet and the video
        for k, depth_m in _depth_frames(pred):
            fr = int(pred.frames[k])
            text = f"flagged: {pred.flag_reasons[k]}".rstrip(": ") if pred.flagged[k] else None
            img = overlay_panel(depth_m, pred.joints2d[k], scores=pred.scores[k], frame=fr, text=text)
            if overlays:
                atomic_write(out / "overlays" / f"{fr:06d}.png", lambda fh: img.save(fh, format="PNG"))
                if k in on_sheet:
                    sheet.append((img, f"frame {fr}"))
            yield img
    if video:
        step = gif_step(len(pred.frames)) if video.lower().endswith(".gif") else 1
        write_video(out / video, (img for k, img in enumerate(images()) if k % step == 0), pred.config.fps / step)
    else:
        for _ in images():
            pass
    if sheet:                      # beside overlays/, so that overlays/*.png stays one file per frame
        img = contact_sheet([i for i, _ in sheet], columns=4, labels=[t for _, t in sheet])
        atomic_write(out / "contact_sheet.png", lambda fh: img.save(fh, format="PNG"))


# ---------------------------------------------------------------- inputs

#: frames read, segmented and put through the network at a time (the refinement's windows:
#: refine.sequence.WINDOW)
CHUNK = 64


@dataclass
class Inputs:
    """What `predict` reads: the camera, the frame rate (None: not stored), the number of frames (None:
    not known before reading, an MKV) and `chunks(n, masks=True)`, which reads the frames again on every
    call, n at a time: (frame numbers (n,), depth (n, H, W) as given: uint16 mm or float m, n given (H, W)
    masks or None each, or the reason an RGB model found no dog; all None with masks=False, which skips
    the RGB model). skipped: ((frame, reason), ...) of the frames the last full pass could not read. Memory: one
    chunk, whatever the recording's length."""
    cam: Intrinsics
    fps: float | None
    length: int | None
    chunks: object
    skipped: tuple = ()


def _given_masks(masks, shape: tuple) -> np.ndarray:
    """(F, H, W) or (H, W) bool-like masks checked against the depth's (F, H, W) shape."""
    m = np.asarray(masks, dtype=bool)
    m = m[None] if m.ndim == 2 else m
    if m.shape != tuple(shape):
        raise InputError(f"masks are {m.shape} but the depth is {tuple(shape)}: one (H, W) mask per frame")
    return m


def open_inputs(depth, intrinsics=None, masks=None, depth_scale=None, camera=None, rgb_model=None, rgb_class=None,
                color_camera=None) -> Inputs:
    """What `predict` takes (a recording path or an array; see `predict`) -> `Inputs`. A recording is
    opened, not read: its frames stream through `Inputs.chunks`. rgb_model: an ONNX segmentation model
    run on the recording's colour images (`segment.rgb`), its masks registered to the depth."""
    if isinstance(depth, (str, Path)):
        if rgb_model is None:
            return _recording_inputs(open_recording(depth, intrinsics, depth_scale, camera), masks)
        from ..segment.rgb import OnnxSegmenter, RgbSegmenter
        onnx = OnnxSegmenter(rgb_model, rgb_class)                 # a bad model fails before the recording
        source = open_recording(depth, intrinsics, depth_scale, camera, color=True, color_camera=color_camera)
        return _recording_inputs(source, masks, RgbSegmenter(onnx, source.cam, source.color_camera))
    if rgb_model is not None:
        raise InputError("an RGB model needs a recording with colour images (a folder with color/, an .mkv or "
                         ".bag), not depth arrays")
    d = np.asarray(depth)
    d = d[None] if d.ndim == 2 else d
    if d.ndim != 3 or not (np.issubdtype(d.dtype, np.integer) or np.issubdtype(d.dtype, np.floating)):
        raise InputError(f"depth must be an (F, H, W) array of millimetres (integers) or metres (floats), "
                         f"not {d.dtype} {d.shape}")
    if intrinsics is None:
        raise InputError("depth arrays need intrinsics: an Intrinsics, a dict, a camera JSON or a sensor name")
    cam = load_camera(intrinsics)
    if d.shape[1:] != (cam.height, cam.width):
        raise InputError(f"depth frames are {d.shape[2]}x{d.shape[1]} but the intrinsics say {cam.width}x{cam.height}")
    given = None if masks is None else _given_masks(masks, d.shape)

    def chunks(n, masks=True):
        for s in range(0, len(d), n):
            yield (np.arange(s, min(s + n, len(d))), d[s:s + n],
                   [None] * len(d[s:s + n]) if given is None or not masks else list(given[s:s + n]))
    return Inputs(cam, None, len(d), chunks)


def _recording_inputs(source, masks, rgb=None) -> Inputs:
    """A FrameSource (io.recording) -> Inputs; masks: (F, H, W) for the readable frames in order, or None
    (the recording's own mask files where present; else rgb, a `segment.rgb.RgbSegmenter`, where given
    and the frame has a colour image; its "no dog" reason takes the mask's place, a str)."""
    given = None if masks is None else np.asarray(masks, dtype=bool)
    inputs = Inputs(source.cam, source.fps, source.length, None)

    def chunks(n, masks=True):
        frames, depth, mask, pos = [], [], [], 0
        for f in source:
            if given is not None and pos >= len(given):
                raise InputError(f"masks has {len(given)} frames but the recording has more: one mask per frame")
            frames.append(f.frame)
            depth.append(f.depth_mm)
            m = f.mask if given is None else given[pos]
            if m is None and rgb is not None and f.color is not None and masks:
                m, reason = rgb.mask(f)
                m = reason or m                             # no dog in the colour image: the frame is skipped
            mask.append(m)
            pos += 1
            if len(frames) == n:
                yield np.array(frames), np.stack(depth), mask
                frames, depth, mask = [], [], []
        if frames:
            yield np.array(frames), np.stack(depth), mask
        inputs.skipped = tuple(source.skipped)
        if given is not None and pos != len(given):
            raise InputError(f"masks has {len(given)} frames but the recording has {pos} readable ones")
    inputs.chunks = chunks
    return inputs


def read_inputs(depth, intrinsics=None, masks=None, depth_scale=None, camera=None):
    """What `predict` takes, all in memory -> (camera, frame numbers (F,), depth (F, H, W) as given,
    masks: a list of F given (H, W) masks or None each, skipped ((frame, reason), ...) of unreadable
    files, the recording's frames per second or None). For short inputs and tests; `predict` streams."""
    inputs = open_inputs(depth, intrinsics, masks, depth_scale, camera)
    parts = list(inputs.chunks(CHUNK))
    shape = (0, inputs.cam.height, inputs.cam.width)
    frames = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0, int)
    return (inputs.cam, frames, np.concatenate([p[1] for p in parts]) if parts else np.zeros(shape, np.uint16),
            [m for p in parts for m in p[2]], list(inputs.skipped), inputs.fps)


# ---------------------------------------------------------------- masks kept small

@dataclass(frozen=True)
class PackedMask:
    """An (H, W) bool mask as its bounding box (top, left, height, width) and the box's bits."""
    shape: tuple
    box: tuple
    bits: np.ndarray

    @staticmethod
    def pack(mask: np.ndarray) -> "PackedMask":
        rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
        if len(rows) == 0:
            return PackedMask(mask.shape, (0, 0, 0, 0), np.zeros(0, np.uint8))
        t, l, h, w = rows[0], cols[0], rows[-1] + 1 - rows[0], cols[-1] + 1 - cols[0]
        return PackedMask(mask.shape, (int(t), int(l), int(h), int(w)), np.packbits(mask[t:t + h, l:l + w]))

    def unpack(self) -> np.ndarray:
        m = np.zeros(self.shape, bool)
        t, l, h, w = self.box
        if h and w:
            m[t:t + h, l:l + w] = np.unpackbits(self.bits, count=h * w).reshape(h, w).astype(bool)
        return m


class StoredMasks:
    """The used frames' dog masks as a sequence of `PackedMask` (len, [k], iteration), their boxes and
    bits on disk in a `FrameStore`: filled chunk by chunk (`add`), then `finish`ed."""

    def __init__(self, store: FrameStore, shape: tuple):
        self.store, self.shape = store, tuple(shape)
        self.boxes = self.ends = self.bits = None
        self._end = 0

    def add(self, packed: list) -> None:
        if not packed:
            return
        self.store.append("mask_box", np.array([p.box for p in packed], dtype=np.int64).reshape(-1, 4))
        ends = self._end + np.cumsum([len(p.bits) for p in packed])
        self.store.append("mask_end", ends.astype(np.int64))
        self.store.append("mask_bits", np.concatenate([p.bits for p in packed]).astype(np.uint8))
        self._end = int(ends[-1])

    def finish(self) -> "StoredMasks":
        self.boxes = np.array(self.store.finish("mask_box", (4,), np.int64))     # 32 B a frame: in memory
        self.ends = np.array(self.store.finish("mask_end", (), np.int64))
        self.bits = self.store.finish("mask_bits", (), np.uint8)
        return self

    def __len__(self) -> int:
        return 0 if self.ends is None else len(self.ends)

    def __getitem__(self, k: int) -> PackedMask:
        start = int(self.ends[k - 1]) if k > 0 else 0
        bits = np.array(self.bits[start:int(self.ends[k])])
        release(self.bits)
        return PackedMask(self.shape, tuple(int(v) for v in self.boxes[k]), bits)

    def __iter__(self):
        return (self[k] for k in range(len(self)))


# ---------------------------------------------------------------- the pipeline

def find_dogs(cam: Intrinsics, frames, depth, given, segmenter=None, progress=None):
    """The dog's mask in each frame (`segment.dog_mask`: a given mask wins, else `segmenter`) -> (positions
    of the frames with a dog, their masks, ((frame, reason), ...) for the others)."""
    keep, masks, skipped = [], [], []
    for k in range(len(frames)):
        try:
            if isinstance(given[k], str):                   # the RGB model's reason for finding no dog
                raise InputError(given[k])
            m = dog_mask(depth_metres(depth[k]), cam, given[k], segmenter() if given[k] is None else None)
            if not m.any():
                raise InputError("empty mask: no dog pixels")
            if m.sum() < MIN_MASK_PIXELS:
                raise InputError(f"mask of {int(m.sum())} pixels: too small to be a dog (at least {MIN_MASK_PIXELS})")
            keep.append(k)
            masks.append(m)
        except InputError as e:
            skipped.append((int(frames[k]), str(e)))
        if progress:
            progress(k + 1, len(frames))
    return np.array(keep, dtype=int), masks, skipped


def _segmenter(cfg: PredictConfig, inputs: Inputs):
    """-> a function giving the recording's one `segment.Segmenter`, made the first time a frame has no
    mask; its background model prepared from frames spread over the recording (a reading pass) unless
    get.reading is set (the recording is being read: a first masked chunk, then unmasked frames), where
    auto falls back to depth continuity."""
    from ..segment import Segmenter, spread_sample
    made = []

    def get():
        if not made:
            method = "continuity" if get.reading and cfg.segment == "auto" else cfg.segment
            seg = Segmenter(inputs.cam, method)
            if method in ("auto", "background") and not get.reading:
                seg.prepare(spread_sample((depth_metres(d) for _, dd, _ in inputs.chunks(CHUNK, masks=False) for d in dd),
                                          length=inputs.length))
            made.append(seg)
        return made[0]
    get.reading = False
    return get


@dataclass
class _Pass1:
    """What the first pass keeps of each used frame: in memory its frame number, depth checks and
    truncation (a few bytes); on disk (`FrameStore`: network_joints3d, network_joints2d, scores,
    mask_area and the packed masks) the rest; and the floor sample and the skipped frames."""
    store: FrameStore
    masks: StoredMasks
    frames: list = field(default_factory=list)
    checks: list = field(default_factory=list)
    truncated: list = field(default_factory=list)
    skipped: list = field(default_factory=list)


def _network_pass(net, cfg: PredictConfig, inputs: Inputs, stage, store: FrameStore) -> tuple:
    """Read, find the dog and run the network chunk by chunk; keep only per-frame results (on disk)."""
    from ..net.infer import predict_frames
    from .checks import depth_reasons, touches_edge
    from ..segment import SpreadSample
    keep_all = _Pass1(store, StoredMasks(store, (inputs.cam.height, inputs.cam.width)))
    floor = SpreadSample(10, inputs.length)
    done, progress = 0, stage("network")
    segmenter = _segmenter(cfg, inputs)
    first = next(inputs.chunks(CHUNK), None)                 # a frame without a mask: the segmenter reads
    if first is not None and any(m is None for m in first[2]):   # the recording before pass 1, not inside it
        segmenter()
    segmenter.reading = True
    for frames, depth, given in inputs.chunks(CHUNK):
        keep, dog_masks, no_dog = find_dogs(inputs.cam, frames, depth, given, segmenter)
        by_pos = dict(zip(keep.tolist(), dog_masks))
        for k in range(len(frames)):
            floor.offer((depth_metres(depth[k]), by_pos.get(k)))
        out = predict_frames(net, inputs.cam, frames[keep], lambda i: depth_metres(depth[keep[i]]), dog_masks,
                             cfg.decoder, cfg.batch, cfg.device, cfg.flip, cfg.scales, cfg.side_check,
                             grow_box=cfg.grow_box and np.array([given[k] is None for k in keep], bool))
        keep_all.skipped += no_dog + list(out.skipped)
        packed = []
        for i, k in enumerate(out.index):
            m = dog_masks[k]
            keep_all.checks.append(depth_reasons(depth_metres(depth[keep[k]]), m))
            keep_all.truncated.append(touches_edge(m))
            packed.append(PackedMask.pack(m))
        keep_all.masks.add(packed)
        keep_all.frames += [int(f) for f in out.frames]
        for name, values in (("network_joints3d", out.joints_cam), ("network_joints2d", out.uv),
                             ("scores", out.score), ("mask_area", out.mask_area)):
            if len(values):
                store.append(name, values)
        done += len(frames)
        if progress:
            progress(done, max(done, inputs.length or 0))
    keep_all.skipped += list(inputs.skipped)
    keep_all.masks.finish()
    return keep_all, floor


def _clouds(inputs: Inputs, used: dict, masks: list, K) -> object:
    """(position among the used frames, its depth cloud) in frame order, read again chunk by chunk.
    used: frame number -> position."""
    from ..refine.mesh_align import depth_cloud
    for frames, depth, _ in inputs.chunks(CHUNK, masks=False):
        for k, fr in enumerate(frames):
            i = used.get(int(fr))
            if i is not None:
                yield i, depth_cloud(depth_metres(depth[k]), masks[i].unpack(), K)


def predict(depth, intrinsics=None, masks=None, *, depth_scale=None, camera=None, rgb_model=None, rgb_class=None,
            color_camera=None, model=None, prior=None, shape_model=None, progress=None, **options) -> Prediction:
    """Depth frames -> `Prediction`.

    depth: an (F, H, W) or (H, W) array (integer millimetres or float metres, 0 = no reading), or a
    recording path (`io.recording.open_recording`: a folder as `rgbddog render` writes, a folder of
    16-bit PNG/TIFF/NPY depth files, one such file, an Azure Kinect .mkv, a RealSense .bag; see
    docs/recordings.md). intrinsics: an `Intrinsics`, a dict, a camera file (ours, Open3D, ROS or OpenCV
    YAML, Azure calibration JSON) or a sensor name (kinect_v2, ...); default: the recording's own.
    depth_scale: metres per depth unit in the files (default the format's: millimetres for PNG);
    camera: read only files whose name starts with this prefix (several cameras in one folder).
    rgb_model: an ONNX segmentation model for the colour images (docs/rgb_masks.md), rgb_class the dog's
    class in its output, color_camera a colour camera file (default: the recording's own).
    masks: (F, H, W) bool, or None (a recording's mask/ files where present, else `segment.dog_mask`
    finds the dog). model, prior, shape_model: paths (default: the shipped ones, `rgbddog.shipped`) or,
    for model and prior, loaded objects. progress(stage, done, total): called as frames go through each
    stage. options: `PredictConfig` fields (profile, decoder, flip, scales, side_check, refine, shape,
    warm_start, temporal, fps, frame, segment, batch, device): the profile's values (`PROFILES`; default
    best) with the options given over them; fps None (the default) is the recording's frame rate, else 30.

    A recording streams: it is read chunk by chunk (once for the network, again for the mesh term), and
    per-frame results go to a `framestore.FrameStore` on disk (about 10 KB a frame, in the system's
    temporary folder) and are walked block by block, so memory does not grow with its length."""
    from ..net.infer import resolve_device
    from ..net.model import load_model
    cfg = PredictConfig.for_profile(**options)
    inputs = open_inputs(depth, intrinsics, masks, depth_scale, camera, rgb_model, rgb_class, color_camera)
    cfg = replace(cfg, fps=resolve_fps(cfg.fps, inputs.fps),      # explicit fps, else the recording's, else 30
                  device=resolve_device(cfg.device))              # auto -> cuda or cpu: what ran is recorded
    # everything that can fail on a bad file fails here, before the long work
    net = model if model is not None and not isinstance(model, (str, Path)) else load_model(model or network_path())
    if cfg.refine != "none":                      # fast too: its linear pose basis is the prior's training poses
        from ..body.params import read_dog_spec
        from ..prior.pose_prior import load_prior
        prior = prior if prior is not None and not isinstance(prior, (str, Path)) else load_prior(prior or prior_path())
        if cfg.shape != "estimate":
            read_dog_spec(cfg.shape)
    stage = (lambda name: (lambda done, total: progress(name, done, total))) if progress else (lambda name: None)

    store = FrameStore()                     # per-frame results on disk: memory flat in the sequence's length
    p1, floor = _network_pass(net, cfg, inputs, stage, store)
    skipped = tuple(sorted(p1.skipped))
    if not p1.frames:
        reasons = "; ".join(f"frame {fr}: {r}" for fr, r in skipped[:3])
        raise InputError(f"no usable frame among {len(skipped)} ({reasons})")
    frames = np.array(p1.frames, dtype=int)
    net_j, net_uv = store.finish("network_joints3d"), store.finish("network_joints2d")
    common = dict(frames=frames, scores=store.finish("scores"), network_joints3d=net_j, network_joints2d=net_uv,
                  mask_area=np.array(store.finish("mask_area")), skipped=skipped, cam=inputs.cam, config=cfg,
                  source=inputs, masks=p1.masks, store=store)
    truncated = np.array(p1.truncated, dtype=bool)
    from ..refine.sequence import choose_dog, combine_with_network, refine
    clear = np.array([not c for c in p1.checks]) & ~truncated    # fully visible, with depth: the shape's evidence
    if cfg.refine not in FIT_MODES:       # none, or fast: joints without a fitted pose (no BVH, glTF, meshes)
        ok = ~bad_frames(net_j)
        joints, uv, fast = net_j, net_uv, {}
        if cfg.refine == "fast" and ok.any():      # in memory: the smoothing takes the whole sequence
            from ..refine.fast import FastConfig, fast_refine, pose_basis
            dog, coeffs, note = choose_dog(cfg.shape, net_j, shape_model or shape_model_path(), clear)
            consecutive = bool(np.all(np.diff(frames) == 1))    # the smoothing takes its frames as consecutive
            joints = fast_refine(np.array(net_j), np.array(common["scores"]),
                                 fps=cfg.fps if cfg.temporal > 0 and consecutive else None,
                                 dog=dog, basis=pose_basis(dog, prior.rows, FastConfig().pose_components))
            uv = project(joints, inputs.cam)
            fast = dict(dog=dog, shape_coefficients=coeffs, notes=(note,) if note else ())
        bones = sequence_bone_lengths(joints, ok) if ok.any() else None
        checks = _checks(inputs.cam, p1, truncated, joints, uv, bones)
        common |= _world(cfg, inputs.cam, floor, _roots(joints))
        return Prediction(joints3d=joints, joints2d=uv, flagged=np.array([bool(r) for r in checks]),
                          flag_reasons=tuple("; ".join(r) for r in checks), **fast, **common)

    dog, coeffs, note = choose_dog(cfg.shape, net_j, shape_model or shape_model_path(), clear)
    K = (inputs.cam.fx, inputs.cam.fy, inputs.cam.cx, inputs.cam.cy)
    clouds = None
    if cfg.refine == "prior+mesh":
        clouds = iter(_clouds(inputs, {int(fr): i for i, fr in enumerate(frames)}, p1.masks, K))
    fit = refine(net_j, net_uv, K, dog, prior, cfg.refine, clouds, cfg.fit_config(),
                 progress=stage(f"fitting ({cfg.refine})"), store=store)
    unfit = fit.flagged                                  # NaN / collapsed network joints: not fitted
    joints, far, fit = combine_with_network(fit, net_j, dog, store=store)   # the guard and the blend
    uv = store.empty("joints2d", net_uv.shape)
    for s, (f, nu, j) in block_rows(fit.flagged, net_uv, joints):
        uv[s] = np.where(f[:, None, None], nu, project(j, inputs.cam))
        release(uv)
    checks = _checks(inputs.cam, p1, truncated, joints, uv, dog.bone_lengths)
    for k in np.flatnonzero(unfit):
        checks[k].insert(0, "prediction unusable (NaN or collapsed joints), not refined")
    for k in np.flatnonzero(far):
        checks[k].insert(0, f"refinement far from the network (fit loss {1000 * fit.loss[k]:.0f} mm, sequence "
                            f"median {1000 * np.nanmedian(fit.loss):.0f} mm): the network's joints kept")
    common |= _world(cfg, inputs.cam, floor, np.where(fit.flagged[:, None], np.nan, _roots(fit.joints_cam)))
    return Prediction(joints3d=joints, joints2d=uv, flagged=np.array([bool(r) for r in checks]),
                      flag_reasons=tuple("; ".join(r) for r in checks), dog=dog, shape_coefficients=coeffs,
                      fit=fit, notes=(note,) if note else (), **common)


def _roots(joints_cam: np.ndarray) -> np.ndarray:
    """(F, 43, 3) joints -> (F, 3) the root's, read block by block (a stored array stays unresident)."""
    out = np.empty((len(joints_cam), 3))
    for s, (j,) in block_rows(joints_cam):
        out[s] = j[:, 0]
    return out


def _checks(cam: Intrinsics, p1: _Pass1, truncated: np.ndarray, joints: np.ndarray, uv: np.ndarray,
            bones) -> list[list[str]]:
    """`pipeline.checks.joint_checks` over the sequence, block by block."""
    out = []
    for s, (j, u) in block_rows(joints, uv):
        out += joint_checks(cam, p1.checks[s], truncated[s], j, u, bones)
    return out
