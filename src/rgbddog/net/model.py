"""Stacked hourglass network (Newell et al. 2016) for the paper's 129 heatmaps.

Written in the manner of nanoGPT's model.py: one config dataclass, short
explicit modules. The paper's configuration is `HourglassConfig()` (2 stacks,
256 features, 256x256 depth input, 129 maps of 64x64, a loss on every stack);
`HourglassConfig.cpu_small()` is a lighter one for this project's CPU runs.

Input: (B, 1, S, S) normalised depth crops. Output: a list, one entry per
stack, of (B, 3 * 43, S/4, S/4) heatmaps ordered joint-major (xy, yz, xz per
joint), as `data.targets.heatmaps`.
"""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..data.targets import PLANE_AXES, PLANES
from ..errors import InputError
from .config import HourglassConfig
from .decode import local_centroid


class Residual(nn.Module):
    """Bottleneck residual block (BN-ReLU-conv, pre-activation), with a 1x1 skip when widths differ."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        mid = c_out // 2
        self.bn1, self.conv1 = nn.BatchNorm2d(c_in), nn.Conv2d(c_in, mid, 1)
        self.bn2, self.conv2 = nn.BatchNorm2d(mid), nn.Conv2d(mid, mid, 3, padding=1)
        self.bn3, self.conv3 = nn.BatchNorm2d(mid), nn.Conv2d(mid, c_out, 1)
        self.skip = nn.Identity() if c_in == c_out else nn.Conv2d(c_in, c_out, 1)

    def forward(self, x):
        y = self.conv1(F.relu(self.bn1(x)))
        y = self.conv2(F.relu(self.bn2(y)))
        y = self.conv3(F.relu(self.bn3(y)))
        return y + self.skip(x)


class Hourglass(nn.Module):
    """One hourglass: recursive down (max-pool) and up (nearest) paths with skip branches."""

    def __init__(self, depth: int, c: int):
        super().__init__()
        self.skip = Residual(c, c)
        self.down = Residual(c, c)
        self.inner = Hourglass(depth - 1, c) if depth > 1 else Residual(c, c)
        self.up = Residual(c, c)

    def forward(self, x):
        skip = self.skip(x)
        y = self.down(F.max_pool2d(x, 2))
        y = self.up(self.inner(y))
        return skip + F.interpolate(y, scale_factor=2, mode="nearest")


class StackedHourglass(nn.Module):
    def __init__(self, cfg: HourglassConfig):
        super().__init__()
        self.cfg = cfg
        c = cfg.features
        # stem: 1 channel at S -> c channels at S/4
        self.stem = nn.Sequential(nn.Conv2d(cfg.in_channels, c // 4, 7, stride=2, padding=3), nn.BatchNorm2d(c // 4), nn.ReLU(),
                                  Residual(c // 4, c // 2), nn.MaxPool2d(2), Residual(c // 2, c // 2), Residual(c // 2, c))
        self.hourglasses = nn.ModuleList([Hourglass(cfg.depth, c) for _ in range(cfg.stacks)])
        self.features = nn.ModuleList([nn.Sequential(Residual(c, c), nn.Conv2d(c, c, 1), nn.BatchNorm2d(c), nn.ReLU())
                                       for _ in range(cfg.stacks)])
        self.heads = nn.ModuleList([nn.Conv2d(c, cfg.out_maps, 1) for _ in range(cfg.stacks)])
        # intermediate supervision: maps and features fed back into the next stack
        self.merge_maps = nn.ModuleList([nn.Conv2d(cfg.out_maps, c, 1) for _ in range(cfg.stacks - 1)])
        self.merge_feats = nn.ModuleList([nn.Conv2d(c, c, 1) for _ in range(cfg.stacks - 1)])

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.stem(x)
        outputs = []
        for k in range(self.cfg.stacks):
            f = self.features[k](self.hourglasses[k](x))
            maps = self.heads[k](f)
            outputs.append(maps)
            if k < self.cfg.stacks - 1:
                x = x + self.merge_feats[k](f) + self.merge_maps[k](maps)
        return outputs


def stacked_mse(outputs: list[torch.Tensor], target: torch.Tensor) -> torch.Tensor:
    """The paper's loss: MSE between the target maps and every stack's maps, summed over stacks."""
    return sum(F.mse_loss(o, target) for o in outputs)


def stacked_coord_l1(outputs: list[torch.Tensor], joints_in: torch.Tensor, input_size: int, radius: int = 2) -> torch.Tensor:
    """Our addition to the paper's loss: mean L1 distance (map pixels) between each map's local
    soft-argmax (the `decode_soft` centroid round its argmax) and the target joint's two coordinates
    in that plane, summed over stacks. It trains the sub-pixel position the decoder reads, which the
    MSE on 32x32 maps barely constrains.

    outputs: list of (B, 3J, H, W); joints_in (B, J, 3) targets in input pixels."""
    B, C, H, W = outputs[0].shape
    p = ((joints_in + 0.5) * (W / input_size) - 0.5).clamp(0, W - 1)
    cols_t = torch.stack([p[..., PLANE_AXES[pl][0]] for pl in PLANES], -1)          # (B, J, 3)
    rows_t = torch.stack([p[..., PLANE_AXES[pl][1]] for pl in PLANES], -1)
    loss = 0.0
    for o in outputs:
        m = o.float().reshape(B, -1, 3, H, W)
        idx = m.detach().flatten(-2).argmax(-1)
        col, row = local_centroid(m, idx // W, idx % W, radius)
        loss = loss + (col - cols_t).abs().mean() + (row - rows_t).abs().mean()
    return loss


def widen_state(small: dict[str, torch.Tensor], wide: StackedHourglass) -> dict[str, torch.Tensor]:
    """A trained model's state dict carried into a wider model of the same layout (more features), so
    that the wider one computes exactly the same maps (Net2Net-style, Chen et al. 2016): every tensor's
    old channels are a prefix of the new ones and keep their values; the new channels keep the wide
    model's fresh initialisation; and every weight from a new input channel to an old output channel
    is zero, so nothing new reaches the old channels (or the 129 maps) until training moves it.
    Batch-norm layers are per channel, so their old channels (statistics included) are unchanged.

    small: state dict of the narrow model; wide: a freshly built wider model. -> the wide state dict."""
    out = {}
    for name, w in wide.state_dict().items():
        s = small[name]
        w = w.clone()
        if s.dim() == 0:                                   # BN's num_batches_tracked
            out[name] = s.clone()
            continue
        w[tuple(slice(0, n) for n in s.shape)] = s
        if s.dim() == 4:                                   # conv weight (out, in, kh, kw)
            w[:s.shape[0], s.shape[1]:] = 0.0
        out[name] = w
    return out


def save_model(model: StackedHourglass, path: str | Path, card: dict | None = None) -> None:
    """Weights as safetensors (atomic), the config and an optional model-card dict in its metadata."""
    from safetensors.torch import save_file
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    meta = {"config": json.dumps(asdict(model.cfg)), "card": json.dumps(card or {})}
    save_file({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}, str(tmp), metadata=meta)
    tmp.replace(path)


def _checked_config(cfg: dict) -> HourglassConfig:
    """The architecture a weights file names, within sane bounds (a corrupt config must not build a
    100 GB model)."""
    if not isinstance(cfg, dict):
        raise ValueError("its config is not a JSON object")
    c = HourglassConfig.from_dict(cfg)
    ints = dict(stacks=(1, 8), features=(4, 1024), depth=(1, 6), input_size=(16, 1024))
    for name, (lo, hi) in ints.items():
        v = getattr(c, name)
        if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
            raise ValueError(f"config {name}={v!r} is outside {lo}..{hi}")
    if c.features % 4 or c.input_size % 2 ** (c.depth + 2) or c.out_maps != 3 * 43 or \
            c.depth_coding not in ("paper", "relative") or not 0 < float(c.offset_range_mm) < 1e6 or \
            c.input not in HourglassConfig.INPUTS or (c.input != "masked" and c.depth_coding != "relative"):
        raise ValueError(f"config {cfg} is not a valid rgbddog architecture")
    return c


def _head(path: Path) -> bytes:
    with open(path, "rb") as f:
        return f.read(2)


def load_model(path: str | Path, device: str = "cpu") -> StackedHourglass:
    """A model saved by `save_model` (safetensors) or a training checkpoint (torch, loaded weights-only).
    A missing, empty, truncated or foreign file, weights of another architecture or NaN/inf weights ->
    a one-line InputError naming the file and the fix."""
    path = Path(path)
    fix = "re-download it, or point --model (or RGBDDOG_MODEL) at another file"
    if path.is_dir():
        raise InputError(f"model file '{path}' is a folder; give the .safetensors file (or a ckpt.pt) inside it")
    if not path.is_file():
        raise InputError(f"model file '{path}' not found")
    if path.stat().st_size == 0:
        raise InputError(f"model file '{path}' is empty (0 bytes: an interrupted copy or download?); {fix}")
    try:
        if path.suffix == ".safetensors":
            from safetensors import safe_open
            with safe_open(str(path), framework="pt") as f:
                meta = f.metadata() or {}
                state = {k: f.get_tensor(k) for k in f.keys()}
            if "config" not in meta:
                raise InputError(f"model file '{path}' has no rgbddog config in its metadata: not written by "
                                 f"rgbddog (save_model or train); {fix}")
            cfg = json.loads(meta["config"])
        else:
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
            if not isinstance(ckpt, dict) or "model" not in ckpt or "model_config" not in ckpt:
                raise InputError(f"model file '{path}' is not an rgbddog training checkpoint (no 'model' and "
                                 f"'model_config'); {fix}")
            state, cfg = ckpt["model"], ckpt["model_config"]
        cfg = _checked_config(cfg)
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 - any failure here means the file is not a usable model
        if type(e).__name__ == "UnpicklingError" and "eights only" in str(e) and \
                _head(path) in (b"PK", b"\x80\x02"):
            raise InputError(f"model file '{path}' holds Python objects besides weights; rgbddog loads checkpoints "
                             f"weights-only (a pickle can run code): not an rgbddog checkpoint; {fix}") from None
        raise InputError(f"model file '{path}' is corrupt or truncated, or not an rgbddog model "
                         f"({type(e).__name__}: {str(e)[:120]}); {fix}") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise InputError(f"model file '{path}' holds no weight tensors; {fix}")
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise InputError(f"model file '{path}': model weights contain NaN/inf ({len(bad)} tensor(s), e.g. "
                         f"'{bad[0]}'): the file is corrupt or training diverged; {fix}")
    model = StackedHourglass(cfg)
    want = model.state_dict()
    missing, extra = sorted(set(want) - set(state)), sorted(set(state) - set(want))
    shapes = [k for k in set(want) & set(state) if tuple(want[k].shape) != tuple(state[k].shape)]
    if missing or extra or shapes:
        what = "; ".join(s for s in (f"missing {missing[:3]}" if missing else "",
                                     f"unexpected {extra[:3]}" if extra else "",
                                     f"other shapes for {sorted(shapes)[:3]}" if shapes else "") if s)
        raise InputError(f"model file '{path}': its weights do not fit the architecture its config names "
                         f"({what}): not an rgbddog model of this version; {fix}")
    model.load_state_dict(state)
    return model.to(device).eval()
