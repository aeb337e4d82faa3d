"""Depth frames -> 3D joints in camera space with a trained network (stage 4 end to end).

`predict_frames` crops each masked depth frame as the training data (supplementary Algorithm 1),
runs the network in batches, decodes the maps (`net.decode`) and undoes the crop
and the depth coding. Frames that cannot be used (no depth on the dog) are reported in
`skipped` and the sequence goes on. Reading recordings and finding the dog are the pipeline's
(`rgbddog.pipeline`).

Output joints are in the camera frame (OpenCV axes: x right, y down, z forward), metres;
pixels are full-image (u, v) with (0, 0) the centre of the top-left pixel.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..data.targets import (CropTransform, box_crop_transform, crop_image, crop_transform, denormalise_joints,
                            depth_input, reference_depth)
from ..camera import Intrinsics
from ..errors import InputError
from .config import DEFAULT_DECODER, DEFAULT_SCALES
from .decode import DECODERS, leg_side_order, unflip_maps
from .model import StackedHourglass


@dataclass(frozen=True)
class NetworkJoints:
    """The network's joints for the frames it could use."""
    index: np.ndarray           # (F,) positions of those frames in the input
    frames: np.ndarray          # (F,) their frame numbers
    joints_cam: np.ndarray      # (F, 43, 3) metres, camera frame
    uv: np.ndarray              # (F, 43, 2) full-image pixels
    score: np.ndarray           # (F, 43) peak heights of the maps (about 1 = confident)
    mask_area: np.ndarray       # (F,) dog pixels in the full image
    skipped: tuple              # ((frame, reason), ...)


def resolve_device(device: str) -> str:
    """'auto' -> cuda (cuda:LOCAL_RANK under torchrun) when torch sees a GPU, else cpu; an explicit device
    is checked: cuda without a GPU, or mps without Metal, is a one-line InputError naming --device auto/cpu."""
    import os
    from .config import check_device
    check_device(device)
    if device == "auto":
        return f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise InputError(f"--device {device}: torch sees no CUDA GPU here (a CPU build of torch, or no driver); "
                             "use --device auto or cpu")
        index = int(device.split(":")[1]) if ":" in device else 0
        if index >= torch.cuda.device_count():
            raise InputError(f"--device {device}: torch sees {torch.cuda.device_count()} GPU(s) (cuda:0 ...); "
                             "pick one of them or use --device auto")
    if device == "mps" and not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
        raise InputError("--device mps: Metal is not available here; use --device auto or cpu")
    return device


def fast_bf16(device: str) -> bool:
    """Whether bf16 autocast pays on this device: CUDA with bf16, or a CPU with AMX / AVX512-BF16."""
    if device.startswith("cuda"):
        return torch.cuda.is_bf16_supported()
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return " amx_bf16" in flags or " avx512_bf16" in flags


def zoom_crops(x: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor | None = None) -> torch.Tensor:
    """Zoom network inputs (B, C, S, S) about the crop centre by `scale` (B,) and move them by `shift`
    (B, 2) input pixels; a joint at input pixel p lands at (p - c) * scale + c + shift, c = (S - 1) / 2.
    Nearest resampling, zeros (no reading) outside: depth is never blended across the silhouette.
    Training augmentation and scale test-time augmentation both use it."""
    B, _, S, _ = x.shape
    theta = torch.zeros(B, 2, 3)
    theta[:, 0, 0] = theta[:, 1, 1] = 1.0 / scale
    if shift is not None:
        theta[:, :, 2] = -(2.0 * shift / S) / scale[:, None]
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    return F.grid_sample(x, grid, mode="nearest", padding_mode="zeros", align_corners=False)


@torch.no_grad()
def predict_maps(model: StackedHourglass, inputs: np.ndarray, device: str = "cpu", bf16: bool = True,
                 flip: bool = False) -> np.ndarray:
    """(B, C, S, S) inputs -> the last stack's maps (B, 129, S/4, S/4) float32.
    flip: also run the mirrored crop and average (test-time augmentation, twice the time)."""
    model.eval()
    with torch.autocast(device.split(":")[0], dtype=torch.bfloat16, enabled=bf16 and fast_bf16(device)):
        x = torch.from_numpy(np.ascontiguousarray(inputs)).to(device, memory_format=torch.channels_last)
        maps = model(x)[-1].float()
        if flip:
            maps = 0.5 * (maps + unflip_maps(model(x.flip(-1))[-1].float()))
        return maps.cpu().numpy()


def predict_joints(model: StackedHourglass, inputs: np.ndarray, decoder: str = "soft", flip: bool = False,
                   scales: tuple = (1.0,), device: str = "cpu", batch: int = 64, bf16: bool = True):
    """(N, C, S, S) inputs -> decoded input-pixel joints (N, 43, 3) and scores (N, 43).

    scales: test-time augmentation over zoomed copies of each crop (`zoom_crops`): every copy is
    predicted (and flipped, with `flip`) and decoded, its joints are mapped back to the original crop,
    and joints and scores are averaged over the copies (len(scales) times the time). Why and the
    measured gain: docs/network.md."""
    if decoder not in DECODERS:
        raise InputError(f"unknown decoder '{decoder}'; choose from {', '.join(DECODERS)}")
    S = model.cfg.input_size
    c = (S - 1) / 2.0
    out_j, out_s = [], []
    for k in range(0, len(inputs), batch):
        x = torch.from_numpy(np.ascontiguousarray(inputs[k:k + batch], dtype=np.float32))
        j_sum, s_sum = 0.0, 0.0
        for scale in scales:
            xs = x if scale == 1.0 else zoom_crops(x, torch.full((len(x),), float(scale)))
            j, s = DECODERS[decoder](predict_maps(model, xs.numpy(), device, bf16, flip), S)
            j[..., :2] = (j[..., :2] - c) / scale + c
            j_sum, s_sum = j_sum + j, s_sum + s
        out_j.append(j_sum / len(scales))
        out_s.append(s_sum / len(scales))
    return np.concatenate(out_j), np.concatenate(out_s)


def joints_to_camera(joints_in: np.ndarray, crop: np.ndarray, ref_depth: np.ndarray, intrinsics: np.ndarray, cfg):
    """Decoded (B, 43, 3) input-pixel joints, their crops (B, 3: a, bx, by), reference depths (B,) and
    intrinsics (B, 4: fx fy cx cy) -> (camera joints (B, 43, 3) m, full-image pixels (B, 43, 2))."""
    cams, uvs = [], []
    for k in range(len(joints_in)):
        fx, fy, cx, cy = intrinsics[k]
        c, uv = denormalise_joints(joints_in[k], CropTransform(*crop[k], cfg.input_size), fx, fy, cx, cy,
                                   offset_range_mm=cfg.offset_range_mm,
                                   ref_depth_m=ref_depth[k] if cfg.depth_coding == "relative" else None)
        cams.append(c)
        uvs.append(uv)
    return np.stack(cams), np.stack(uvs)


def camera_joints(joints_in: np.ndarray, score: np.ndarray, crop: np.ndarray, ref_depth: np.ndarray,
                  intrinsics: np.ndarray, cfg, side_check: bool = True):
    """Decoded joints (B, 43, 3) and scores (B, 43) -> (camera joints (B, 43, 3) m, pixels (B, 43, 2),
    scores (B, 43)): undo crop and depth coding (`joints_to_camera`), then optionally the left/right
    side check (`decode.leg_side_order`)."""
    jc, uv = joints_to_camera(joints_in, crop, ref_depth, intrinsics, cfg)
    if side_check:
        order = leg_side_order(jc)
        jc, uv = (np.take_along_axis(a, order[..., None], 1) for a in (jc, uv))
        score = np.take_along_axis(score, order, 1)
    return jc, uv, score


def prepare_frame(depth_m: np.ndarray, mask: np.ndarray, model: StackedHourglass, box=None):
    """One full frame -> (network input (C, S, S), crop transform, reference depth). box: (x0, x1, y0, y1)
    full-image pixels to crop (Algorithm 1) instead of the mask's bounding box."""
    S = model.cfg.input_size
    tf = crop_transform(mask, S) if box is None else box_crop_transform(*box, S)
    crop_d = crop_image(depth_m, mask, tf)
    crop_m = crop_image(mask.astype(float), mask, tf) > 0
    ref = reference_depth(crop_d, crop_m)
    pairs = [] if model.cfg.input == "depth_only" else [(crop_d, crop_m)]
    if model.cfg.sees_unmasked:                  # every reading in the crop: the mask placed it and gave ref
        full_d = crop_image(depth_m, np.ones(mask.shape, bool), tf)
        pairs.append((full_d, full_d > 0))
    x = np.concatenate([depth_input(d, m, model.cfg.depth_coding, model.cfg.offset_range_mm, ref_depth_m=ref)
                        for d, m in pairs])
    return x, tf, ref


#: A side of the mask's box moves out to the first pass's joints only when they lie more than this beyond it
#: (full-image pixels): in training the true joints lie up to ~2 px beyond the silhouette's box too (ear
#: tips, the muzzle), and growing by that much made the crop worse where the mask's box was right
GROW_BEYOND_PX = 2.0


def grown_boxes(masks: list, uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """Dog masks [(H, W) bool] and a first pass's joints in full-image pixels (B, 43, 2) -> crop boxes
    (B, 4: x0, x1, y0, y1): each mask's bounding box with every side that the joints pass by more than
    GROW_BEYOND_PX moved out to them (never in), within the image. Why: a depth segmenter's mask misses
    the dog's unread pixels (a thin tail seen edge-on has almost no readings), so its box ends short of
    the silhouette's box the network was trained on, and the network places the tail and paws by the
    crop's edges (docs/segmentation.md, "the crop's box")."""
    out = np.zeros((len(masks), 4))
    for k, m in enumerate(masks):
        ys, xs = np.nonzero(m)
        box = np.array([xs.min(), xs.max(), ys.min(), ys.max()], float)
        ext = np.array([uv[k, :, 0].min(), uv[k, :, 0].max(), uv[k, :, 1].min(), uv[k, :, 1].max()])
        beyond = (ext - box) * np.array([-1, 1, -1, 1]) > GROW_BEYOND_PX
        box = np.where(beyond, ext, box)
        out[k] = np.clip(box, 0, [width - 1, width - 1, height - 1, height - 1])
    return out


def predict_frames(model: StackedHourglass, cam: Intrinsics, frames, depth_m, masks, decoder: str = DEFAULT_DECODER,
                   batch: int = 16, device: str = "cpu", flip: bool = True, scales: tuple = DEFAULT_SCALES,
                   side_check: bool = True, progress=None, grow_box=False) -> NetworkJoints:
    """Frame numbers (F,), a depth accessor depth_m(k) -> (H, W) metres and dog masks (F, H, W) bool -> the
    network's joints. A frame whose crop cannot be coded (no depth on the dog) is skipped with its reason.
    flip, scales: test-time augmentation (`predict_joints`); side_check: exchange leg chains that lie on
    the wrong side of the body (`decode.leg_side_order`). grow_box (a bool, or (F,) bools: which frames):
    first one plain pass on the mask's crop, then the passes above on a crop whose box is grown to that
    pass's joints (`grown_boxes`; for masks a segmenter found: one more pass). See docs/network.md and,
    for grow_box, docs/segmentation.md ("The crop's box from a first pass")."""
    if decoder not in DECODERS:
        raise InputError(f"unknown decoder '{decoder}'; choose from {', '.join(DECODERS)}")
    cfg = model.cfg
    out = {k: [] for k in ("index", "frames", "joints_cam", "uv", "score", "mask_area")}
    skipped = []
    pending = []

    grow = np.broadcast_to(np.asarray(grow_box, bool), (len(frames),))

    def regrow():
        """The pending frames that grow their box: a first pass, then their inputs cropped again."""
        rows = [i for i, p in enumerate(pending) if grow[p[5]]]
        if not rows:
            return
        j_in, _ = predict_joints(model, np.stack([pending[i][1] for i in rows]), decoder, False, (1.0,),
                                 device, batch)
        crops = np.array([[pending[i][2].a, pending[i][2].bx, pending[i][2].by] for i in rows])
        _, uv = joints_to_camera(j_in, crops, np.array([pending[i][3] for i in rows]),
                                 np.tile([cam.fx, cam.fy, cam.cx, cam.cy], (len(rows), 1)), cfg)
        boxes = grown_boxes([masks[pending[i][5]] for i in rows], uv, cam.width, cam.height)
        for i, box in zip(rows, boxes):
            fr, _, _, _, area, k = pending[i]
            x, tf, ref = prepare_frame(depth_m(k), masks[k], model, box)
            pending[i] = (fr, x, tf, ref, area, k)

    def flush():
        if not pending:
            return
        regrow()
        j_in, score = predict_joints(model, np.stack([p[1] for p in pending]), decoder, flip, scales, device, batch)
        crops = np.array([[p[2].a, p[2].bx, p[2].by] for p in pending])
        jc, uv, score = camera_joints(j_in, score, crops, np.array([p[3] for p in pending]),
                                      np.tile([cam.fx, cam.fy, cam.cx, cam.cy], (len(pending), 1)), cfg, side_check)
        out["index"] += [p[5] for p in pending]
        out["frames"] += [p[0] for p in pending]
        out["mask_area"] += [p[4] for p in pending]
        out["joints_cam"] += list(jc)
        out["uv"] += list(uv)
        out["score"] += list(score)
        pending.clear()

    for k, fr in enumerate(frames):
        try:
            x, tf, ref = prepare_frame(depth_m(k), masks[k], model)
            pending.append((int(fr), x, tf, ref, int(masks[k].sum()), k))
        except InputError as e:
            skipped.append((int(fr), str(e)))
        if len(pending) == batch:
            flush()
        if progress:
            progress(k + 1, len(frames))
    flush()
    empty = np.zeros((0, 43, 3)), np.zeros((0, 43, 2)), np.zeros((0, 43))
    return NetworkJoints(np.array(out["index"], dtype=int), np.array(out["frames"], dtype=int), *(np.stack(out[k]) if out["frames"] else e
                         for k, e in zip(("joints_cam", "uv", "score"), empty)),
                         np.array(out["mask_area"], dtype=int), tuple(skipped))
