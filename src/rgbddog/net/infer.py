"""Depth frames -> 3D joints in camera space with a trained network (stage 4 end to end).

`predict_frames` crops each frame as the training data (supplementary Algorithm 1),
runs the network in batches, decodes the maps (`net.decode`) and undoes the crop
and the depth coding. Frames that cannot be used (unreadable, empty mask, no depth
on the dog) are reported in `skipped` and the sequence goes on.

Output joints are in the camera frame (OpenCV axes: x right, y down, z forward), metres;
pixels are full-image (u, v) with (0, 0) the centre of the top-left pixel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..data.targets import crop_image, crop_transform, denormalise_joints, depth_input, reference_depth
from ..errors import InputError
from ..io.frames import FrameFile, read_depth_png, read_mask_png
from ..io.segment import mask_from_depth
from ..render.camera import Intrinsics
from .decode import DECODERS
from .model import StackedHourglass
from .train import predict_maps


@dataclass(frozen=True)
class Prediction:
    frames: np.ndarray          # (F,) frame numbers of the frames that were processed
    joints_cam: np.ndarray      # (F, 43, 3) metres, camera frame
    uv: np.ndarray              # (F, 43, 2) full-image pixels
    score: np.ndarray           # (F, 43) peak heights of the maps (about 1 = confident)
    mask_area: np.ndarray       # (F,) dog pixels in the full image
    skipped: tuple              # ((frame, reason), ...)


def prepare_frame(depth_m: np.ndarray, mask: np.ndarray, model: StackedHourglass):
    """One full frame -> (network input (C, S, S), crop transform, reference depth)."""
    S = model.cfg.input_size
    tf = crop_transform(mask, S)
    crop_d = crop_image(depth_m, mask, tf)
    crop_m = crop_image(mask.astype(float), mask, tf) > 0
    ref = reference_depth(crop_d, crop_m)
    x = depth_input(crop_d, crop_m, model.cfg.depth_coding, model.cfg.offset_range_mm)
    return x, tf, ref


def predict_frames(model: StackedHourglass, cam: Intrinsics, files: list[FrameFile], decoder: str = "soft",
                   batch: int = 16, device: str = "cpu", flip: bool = True, progress=None) -> Prediction:
    """flip: average with the mirrored crop's maps (test-time augmentation; see docs/network.md)."""
    if decoder not in DECODERS:
        raise InputError(f"unknown decoder '{decoder}'; choose from {', '.join(DECODERS)}")
    decode = DECODERS[decoder]
    cfg = model.cfg
    out = {k: [] for k in ("frames", "joints_cam", "uv", "score", "mask_area")}
    skipped = []
    pending = []

    def flush():
        if not pending:
            return
        maps = predict_maps(model, np.stack([p[1] for p in pending]), device, flip=flip)
        j_in, score = decode(maps, cfg.input_size)
        for k, (frame, _, tf, ref, area) in enumerate(pending):
            jc, uv = denormalise_joints(j_in[k], tf, cam.fx, cam.fy, cam.cx, cam.cy,
                                        offset_range_mm=cfg.offset_range_mm,
                                        ref_depth_m=ref if cfg.depth_coding == "relative" else None)
            for key, val in (("frames", frame), ("joints_cam", jc), ("uv", uv), ("score", score[k]), ("mask_area", area)):
                out[key].append(val)
        pending.clear()

    for n, f in enumerate(files):
        try:
            depth = read_depth_png(f.depth)
            if depth.shape != (cam.height, cam.width):
                raise InputError(f"image is {depth.shape[1]}x{depth.shape[0]} but the intrinsics say "
                                 f"{cam.width}x{cam.height}")
            mask = read_mask_png(f.mask, depth.shape) if f.mask else mask_from_depth(depth, cam.fx, cam.fy, cam.cx, cam.cy)
            if not mask.any():
                raise InputError("empty mask: no dog pixels")
            x, tf, ref = prepare_frame(depth, mask, model)
            pending.append((f.frame, x, tf, ref, int(mask.sum())))
        except InputError as e:
            skipped.append((f.frame, str(e)))
        if len(pending) == batch:
            flush()
        if progress:
            progress(n + 1, len(files))
    flush()
    if not out["frames"]:
        reasons = "; ".join(f"frame {fr}: {r}" for fr, r in skipped[:3])
        raise InputError(f"no usable frame among {len(files)} ({reasons})")
    return Prediction(np.array(out["frames"]), np.stack(out["joints_cam"]), np.stack(out["uv"]),
                      np.stack(out["score"]), np.array(out["mask_area"]), tuple(skipped))
