"""Heatmaps -> joint coordinates in the network input (J3D256 of the crop), batched.

Two decoders, both returning (B, J, 3) input-pixel coordinates and (B, J) scores:

- `decode_paper` (paper Sec. 3.3.1): per map the argmax plus Newell's quarter-pixel
  offset towards the higher neighbour; per axis the value from the highest-peak
  plane containing that axis (so the best plane gives two coordinates and the
  second-best the third).
- `decode_soft` (sub-pixel): per map a soft-argmax (centroid of the positive
  values) in a (2r+1)^2 window around the argmax; per axis the peak-weighted mean
  of the two planes that contain it.

`decode_paper` then resolves left/right pairs as the paper: when the two joints of a
pair land within `pair_px` heatmap pixels of each other in xy, the more confident one
keeps the place and the other takes its second mode (the highest peak outside a
window around the first, decoded the same way). `decode_soft` does not by default
(`pair_px=0`): seen from the side, a dog's left and right legs do project onto the same
pixels, and on validation shards the rule cost more than it gained (docs/network.md).

Maps are (B, 3J, H, W), joint-major (xy, yz, xz per joint, as `data.targets.heatmaps`);
map "ab" has coordinate a along columns and b along rows.
"""
from __future__ import annotations

import numpy as np
import torch

from ..body.skeleton import JOINT_INDEX, LEG_CHAINS, MIRROR, NUM_JOINTS, SYMMETRIC_PAIRS

# for axis x, y, z: the two planes that contain it and whether it is the plane's column (0) or row (1)
_AXIS_PLANES = (((0, 0), (2, 0)), ((0, 1), (1, 0)), ((1, 1), (2, 1)))
SUPPRESS_PX = 2          # second mode: the highest peak outside a 5x5 window around the first


def _peaks(maps: np.ndarray, exclude: np.ndarray | None = None):
    """(B, J, 3, H, W) -> argmax rows, cols, values (B, J, 3), skipping pixels where `exclude` (bool) is True."""
    B, J, P, H, W = maps.shape
    m = maps if exclude is None else np.where(exclude, -np.inf, maps)
    flat = m.reshape(B, J, P, H * W)
    idx = flat.argmax(-1)
    val = np.take_along_axis(flat, idx[..., None], -1)[..., 0]
    return idx // W, idx % W, val


def _window_around(rows, cols, H, W, r=SUPPRESS_PX):
    """(B, J, 3) peak positions -> (B, J, 3, H, W) bool, True within r pixels (Chebyshev) of the peak."""
    gr = np.arange(H)[:, None]
    gc = np.arange(W)[None, :]
    return (np.abs(gr - rows[..., None, None]) <= r) & (np.abs(gc - cols[..., None, None]) <= r)


def _quarter_offset(maps, rows, cols):
    """Newell's offset: +-0.25 px along each axis towards the higher neighbour (none at the border)."""
    H, W = maps.shape[-2:]
    take = lambda r, c: np.take_along_axis(maps.reshape(*maps.shape[:3], H * W),
                                           (np.clip(r, 0, H - 1) * W + np.clip(c, 0, W - 1))[..., None], -1)[..., 0]
    dc = 0.25 * np.sign(take(rows, cols + 1) - take(rows, cols - 1)) * ((cols > 0) & (cols < W - 1))
    dr = 0.25 * np.sign(take(rows + 1, cols) - take(rows - 1, cols)) * ((rows > 0) & (rows < H - 1))
    return cols + dc, rows + dr


def local_centroid(maps: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor, radius: int):
    """Centroid of max(map, 0) in the (2r+1)^2 window round given peaks, differentiable in the maps
    (training uses it for the coordinate loss, so it learns what `decode_soft` reads).

    maps (..., H, W); rows, cols (...) integer peak positions -> (col, row) (...) sub-pixel, the
    peak itself where the window holds no positive value."""
    H, W = maps.shape[-2:]
    d = torch.arange(-radius, radius + 1, device=maps.device)
    r = rows[..., None] + d                                       # (..., 2r+1)
    c = cols[..., None] + d
    inside = ((r >= 0) & (r < H))[..., :, None] & ((c >= 0) & (c < W))[..., None, :]
    flat_idx = (r.clamp(0, H - 1)[..., :, None] * W + c.clamp(0, W - 1)[..., None, :]).flatten(-2)
    w = (torch.gather(maps.flatten(-2), -1, flat_idx).clamp(min=0) * inside.flatten(-2)).unflatten(-1, inside.shape[-2:])
    total = w.sum((-2, -1))
    safe = total.clamp(min=1e-12)
    col = (w.sum(-2) * c).sum(-1) / safe
    row = (w.sum(-1) * r).sum(-1) / safe
    ok = total > 1e-12
    return torch.where(ok, col, cols.to(col.dtype)), torch.where(ok, row, rows.to(row.dtype))


def _soft_offset(maps, rows, cols, radius):
    """numpy wrapper of `local_centroid` -> (col, row) sub-pixel."""
    c, r = local_centroid(torch.from_numpy(maps), torch.from_numpy(rows), torch.from_numpy(cols), radius)
    return c.numpy(), r.numpy()


def _combine(cols, rows, vals, weighted: bool):
    """Per-plane (col, row, value) (B, J, 3) -> coordinates (B, J, 3) and score (B, J)."""
    out = np.empty(cols.shape[:2] + (3,))
    for axis, ((p1, k1), (p2, k2)) in enumerate(_AXIS_PLANES):
        a1 = (cols, rows)[k1][..., p1]
        a2 = (cols, rows)[k2][..., p2]
        v1, v2 = vals[..., p1], vals[..., p2]
        if weighted:
            w1, w2 = np.maximum(v1, 1e-6), np.maximum(v2, 1e-6)
            out[..., axis] = (w1 * a1 + w2 * a2) / (w1 + w2)
        else:
            out[..., axis] = np.where(v1 >= v2, a1, a2)
    return out, vals.max(-1)


def _decode(maps, input_size, soft, radius, pair_px):
    maps = np.asarray(maps, dtype=np.float64)
    B, C, H, W = maps.shape
    if C != 3 * NUM_JOINTS:
        raise ValueError(f"expected {3 * NUM_JOINTS} maps, got {C}")
    maps = maps.reshape(B, NUM_JOINTS, 3, H, W)

    def locate(exclude=None):
        rows, cols, vals = _peaks(maps, exclude)
        if soft:
            c, r = _soft_offset(maps, rows, cols, radius)
        else:
            c, r = _quarter_offset(maps, rows, cols)
        coords, score = _combine(c, r, vals, weighted=soft)
        return coords, score, (rows, cols)

    coords, score, (rows, cols) = locate()
    if pair_px > 0:
        second, second_score, _ = locate(_window_around(rows, cols, H, W))
        for a, b in SYMMETRIC_PAIRS:
            same = np.linalg.norm(coords[:, a, :2] - coords[:, b, :2], axis=-1) < pair_px
            loser_is_a = score[:, a] < score[:, b]
            for j, pick in ((a, same & loser_is_a), (b, same & ~loser_is_a)):
                coords[pick, j] = second[pick, j]
                score[pick, j] = second_score[pick, j]
    return (coords + 0.5) * (input_size / W) - 0.5, score


def decode_paper(maps: np.ndarray, input_size: int, pair_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """(B, 3J, H, W) maps -> (J3D in input pixels (B, J, 3), score (B, J)); the paper's argmax decoder."""
    return _decode(maps, input_size, soft=False, radius=0, pair_px=pair_px)


def decode_soft(maps: np.ndarray, input_size: int, radius: int = 2, pair_px: float = 0.0):
    """(B, 3J, H, W) maps -> (J3D in input pixels (B, J, 3), score (B, J)); local soft-argmax decoder."""
    return _decode(maps, input_size, soft=True, radius=radius, pair_px=pair_px)


def unflip_maps(maps: torch.Tensor) -> torch.Tensor:
    """Maps predicted for a left-right mirrored crop -> maps of the original crop: swap left and right
    joints, and flip the columns of the xy and xz maps (x runs along their columns; yz has none)."""
    B, _, H, W = maps.shape
    m = maps.reshape(B, NUM_JOINTS, 3, H, W)[:, torch.as_tensor(MIRROR)]
    return torch.stack([m[:, :, 0].flip(-1), m[:, :, 1], m[:, :, 2].flip(-1)], 2).reshape(B, -1, H, W)


DECODERS = {"soft": decode_soft, "paper": decode_paper}      # keys: net.config.DECODER_NAMES


def left_axis(joints: np.ndarray) -> np.ndarray:
    """(B, 43, 3) joints (any right-handed metric frame) -> (B, 3) unit vector towards the dog's left:
    up x forward, forward = tail base -> neck, up = away from the feet (the spine's mean above the
    legs' mean), orthogonal to forward."""
    j = np.asarray(joints, dtype=np.float64)
    fwd = j[:, JOINT_INDEX["neck01"]] - j[:, JOINT_INDEX["tailBase"]]
    fwd /= np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)
    spine = [JOINT_INDEX[n] for n in ("root", "spine01", "spine02", "neck01", "tailBase")]
    legs = [i for pair in LEG_CHAINS for chain in pair for i in chain]
    up = j[:, spine].mean(1) - j[:, legs].mean(1)
    up -= (up * fwd).sum(-1, keepdims=True) * fwd
    up /= np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-9)
    return np.cross(up, fwd)


def leg_side_order(joints_cam: np.ndarray) -> np.ndarray:
    """Left/right check (ours): a dog's left legs lie on its left. Where the front (or hind) leg chain
    the network called left lies, on average over its joints, to the right of the one it called right
    (along the body's own `left_axis`), the two chains exchange labels. Camera frame, metres.

    joints_cam (B, 43, 3) -> (B, 43) joint order: `np.take_along_axis(a, order[..., None], 1)` applies
    it to joints, pixels or (with order alone) scores."""
    j = np.asarray(joints_cam, dtype=np.float64)
    left = left_axis(j)
    order = np.tile(np.arange(NUM_JOINTS), (len(j), 1))
    for lc, rc in LEG_CHAINS:
        wrong = ((j[:, lc] - j[:, rc]) * left[:, None]).sum(-1).mean(1) < 0
        order[np.ix_(wrong, lc + rc)] = rc + lc
    return order
