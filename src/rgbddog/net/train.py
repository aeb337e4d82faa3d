"""Training of the stacked hourglass on rendered shards (nanoGPT's train.py in spirit: one config,
one explicit loop).

    rgbddog train --data DATASET_DIR --out RUN_DIR [--model cpu_small] [--steps N] [--minutes M]
    torchrun --nproc_per_node 4 -m rgbddog train --data ... --out ...      # several GPUs (DDP)

- Options: `net.config.TrainConfig` (one `rgbddog train` option per field; `TrainConfig.validate`).

- Resumable: RUN_DIR/ckpt.pt (weights, optimiser, step; written atomically every `ckpt_minutes`,
  every `ckpt_steps` steps if set, and at the end) is picked up by a rerun with the same RUN_DIR; the
  batch order and the augmentation are functions of (seed, step), so a resumed run sees what the killed
  one would have. A checkpoint of another `--model` is refused with the model to use.
- One run per RUN_DIR: RUN_DIR/train.lock (pid and host) refuses a second run while the first lives;
  a killed run's lock is taken over.
- Progress on stderr: step, loss, images/s, and the validation PA-MPJPE / PCK every `eval_every`.
- RUN_DIR/log.jsonl: one line per evaluation (step, hours, loss, metrics): accuracy against time.
- Augmentation (batched, torch): scale/shift of the crop, left/right mirroring, depth noise and
  dropped pixels, one random occluding square.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from ..body.skeleton import MIRROR
from ..data.dataset import load_split
from ..data.targets import CropTransform, depth_input, heatmaps, normalise_joints, reference_depth
from ..errors import InputError
from ..files import pid_alive
from ..eval.metrics import metrics_3d
from .infer import fast_bf16, joints_to_camera, predict_joints, resolve_device, zoom_crops
from .config import HourglassConfig, TrainConfig
from .model import (StackedHourglass, load_model, save_model, stacked_coord_l1, stacked_mse,
                    widen_state)


# ---------------------------------------------------------------- data

@dataclass(frozen=True)
class Samples:
    """Network inputs (N, C, S, S) float32 and targets J3D in input pixels (N, 43, 3), plus what
    evaluation needs to go back to camera space."""
    inputs: np.ndarray
    joints_in: np.ndarray
    crop: np.ndarray
    ref_depth: np.ndarray
    intrinsics: np.ndarray
    joints_cam: np.ndarray
    uv: np.ndarray


def prepare(arrays: dict, mcfg: HourglassConfig) -> Samples:
    """Shard arrays (`load_split`) -> inputs and coded targets for this model's depth coding."""
    S = arrays["depth"].shape[-1]
    if S != mcfg.input_size:
        raise InputError(f"dataset crops are {S}x{S} but the model takes {mcfg.input_size}: "
                         "set crop_size in the dataset config to the model's input_size")
    depth_m = arrays["depth"].astype(np.float32) / 1000.0
    n = len(depth_m)
    ref = np.array([reference_depth(depth_m[i], arrays["mask"][i]) if (arrays["mask"][i] & (depth_m[i] > 0)).any()
                    else arrays["joints_cam"][i, 0, 2] for i in range(n)])
    inputs = depth_input(depth_m, arrays["mask"], mcfg.depth_coding, mcfg.offset_range_mm, ref_depth_m=ref)
    joints_in = np.empty((n, 43, 3), np.float32)
    for i in range(n):
        tf = CropTransform(*arrays["crop"][i], S)
        joints_in[i] = normalise_joints(arrays["uv"][i], arrays["joints_cam"][i, :, 2], tf,
                                        offset_range_mm=mcfg.offset_range_mm,
                                        ref_depth_m=ref[i] if mcfg.depth_coding == "relative" else None)
    return Samples(inputs, joints_in, arrays["crop"], ref, arrays["intrinsics"], arrays["joints_cam"], arrays["uv"])


def augment(x: torch.Tensor, j: torch.Tensor, gen: torch.Generator):
    """Batched augmentation of inputs (B, C, S, S) and joints in input pixels (B, 43, 3)."""
    B, C, S, _ = x.shape
    u = lambda *shape: torch.rand(*shape, generator=gen)
    # scale / shift of the crop
    scale = 0.85 + 0.3 * u(B)
    shift = (u(B, 2) - 0.5) * 0.16 * S
    x = zoom_crops(x, scale, shift)
    c = (S - 1) / 2.0
    j = j.clone()
    j[..., :2] = (j[..., :2] - c) * scale[:, None, None] + c + shift[:, None, :]
    # mirror: flip the image, reflect x, swap left and right joints
    flip = u(B) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(-1), x)
    jm = j[:, torch.as_tensor(MIRROR)].clone()
    jm[..., 0] = S - 1 - jm[..., 0]
    j = torch.where(flip[:, None, None], jm, j)
    # depth noise on the dog, dropped pixels, and one occluding square (all channels zero = no reading)
    noise = torch.randn(B, 1, S, S, generator=gen) * (0.01 * u(B))[:, None, None, None]
    x[:, :1] = torch.where(x[:, -1:] > 0, x[:, :1] + noise, x[:, :1])
    keep = (u(B, 1, S, S) > 0.05 * u(B)[:, None, None, None]).float()
    side = (0.1 + 0.3 * u(B)) * S * (u(B) < 0.5)
    x0, y0 = u(B) * S, u(B) * S
    g = torch.arange(S).float()
    sq = ((g[None, :] >= x0[:, None]) & (g[None, :] < x0[:, None] + side[:, None]))[:, None, :] & \
         ((g[None, :] >= y0[:, None]) & (g[None, :] < y0[:, None] + side[:, None]))[:, :, None]
    x = x * keep * (~sq[:, None]).float()
    return x, j


def target_maps(joints_in: np.ndarray, mcfg: HourglassConfig) -> torch.Tensor:
    return torch.from_numpy(heatmaps(joints_in, mcfg.input_size, mcfg.heatmap_size))


# ---------------------------------------------------------------- evaluation

def validate(model, val: Samples, device) -> dict:
    j_in, _ = predict_joints(model, val.inputs, device=device)
    cam, _ = joints_to_camera(j_in, val.crop, val.ref_depth, val.intrinsics, model.cfg)
    m = metrics_3d(cam, val.joints_cam)
    return {"MPJPE": m["MPJPE"]["All"], "PA-MPJPE": m["PA-MPJPE"]["All"], "PA-PCK3D": m["PA-PCK3D"]["All"]}


# ---------------------------------------------------------------- loop

def _lr(cfg: TrainConfig, step: int) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(t, 1.0))))


def _save_checkpoint(path: Path, model, opt, step: int, cfg: TrainConfig, elapsed_s: float):
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save({"model": model.state_dict(), "optim": opt.state_dict(), "step": step, "elapsed_s": elapsed_s,
                "model_config": asdict(model.cfg), "train_config": asdict(cfg)}, tmp)
    os.replace(tmp, path)


def train(cfg: TrainConfig, log=lambda s: print(s, file=sys.stderr, flush=True)) -> Path:
    """Train (or resume) into cfg.out; returns the path of the final weights (model.safetensors).
    A bad option (`TrainConfig.validate`) raises InputError before anything is written."""
    cfg.validate()
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if world > 1:
        torch.distributed.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    device = resolve_device(cfg.device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    mcfg = HourglassConfig.named(cfg.model)
    out = Path(cfg.out)

    # a second run into the same folder is refused at once (not after loading the data); under torchrun
    # rank 0 holds the lock for all ranks
    lock = _RunLock(out) if rank == 0 else None
    try:
        ck = _read_checkpoint(out / "ckpt.pt", cfg, mcfg)
        train_set, val_set, N = _load_data(cfg, mcfg, rank, log)
        return _train(cfg, mcfg, out, device, world, rank, train_set, val_set, N, log, ck)
    finally:
        if lock is not None:
            lock.release()
        if world > 1:
            torch.distributed.destroy_process_group()


def _read_checkpoint(path: Path, cfg: TrainConfig, mcfg: HourglassConfig) -> dict | None:
    """RUN/ckpt.pt as a dict (None when there is none); a one-line InputError when it does not load, or
    was made with another model config (which is not corruption: the message names the right --model)."""
    if not path.is_file():
        return None
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001
        raise InputError(f"checkpoint '{path}' is corrupt ({type(e).__name__}): delete it to start over") from None
    if not isinstance(ck, dict):
        raise InputError(f"checkpoint '{path}' is corrupt (not a training checkpoint): delete it to start over")
    made_with = ck.get("model_config")
    if isinstance(made_with, dict) and made_with != asdict(mcfg):
        name = HourglassConfig.name_of(made_with)
        raise InputError(f"checkpoint in '{path.parent}' was made with model {name or '(a config with no name)'}, "
                         f"not {cfg.model}: " + (f"use --model {name} to resume, " if name else "")
                         + "or a new --out")
    return ck


def _load_data(cfg: TrainConfig, mcfg: HourglassConfig, rank: int, log):
    """The training split of cfg.data, less every k-th shard (validation), prepared for the model."""
    t_load = time.time()
    arrays = load_split(cfg.data, "train")
    val_mask = arrays["shard"] % cfg.val_every_kth_shard == 0
    n_shards = len(np.unique(arrays["shard"]))
    if n_shards == 1:                          # k cannot help: a lone shard is always the validation shard
        raise InputError(f"the dataset in '{cfg.data}' has 1 shard with training samples, used for validation: "
                         "generate at least 2 (more dogs, motions, or \"mirror\": true in its config)")
    if val_mask.all() or not val_mask.any():
        raise InputError(f"--val-every-kth-shard {cfg.val_every_kth_shard} leaves {int((~val_mask).sum())} training "
                         f"and {int(val_mask.sum())} validation samples in '{cfg.data}': choose k so both have some")
    train_set = prepare({k: v[~val_mask] for k, v in arrays.items()}, mcfg)
    val_idx = np.flatnonzero(val_mask)
    val_idx = val_idx[np.random.default_rng(cfg.seed).permutation(len(val_idx))[:cfg.val_samples]]
    val_set = prepare({k: v[val_idx] for k, v in arrays.items()}, mcfg)
    del arrays
    N = len(train_set.inputs)
    if rank == 0:
        log(f"data: {N} training / {len(val_set.inputs)} validation samples ({time.time() - t_load:.0f} s to load)")

    return train_set, val_set, N


def _train(cfg, mcfg, out, device, world, rank, train_set, val_set, N, log, ck) -> Path:
    model = StackedHourglass(mcfg).to(device, memory_format=torch.channels_last)
    use_bf16 = cfg.bf16 and fast_bf16(device)
    if cfg.optimizer == "rmsprop":
        opt = torch.optim.RMSprop(model.parameters(), lr=cfg.lr)
    else:
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    ckpt_path = out / "ckpt.pt"
    step, elapsed = 0, 0.0
    if ck is not None:
        try:
            model.load_state_dict(ck["model"])
            opt.load_state_dict(ck["optim"])
            step, elapsed = int(ck["step"]), float(ck["elapsed_s"])
        except Exception as e:  # noqa: BLE001
            raise InputError(f"checkpoint '{ckpt_path}' is corrupt ({type(e).__name__}): delete it to start over") from None
        if rank == 0:
            log(f"resumed from {ckpt_path} at step {step} ({elapsed / 3600:.2f} h trained)")
    elif cfg.init_from:
        start = load_model(cfg.init_from)
        widen = start.cfg != mcfg
        if widen and not (replace(start.cfg, features=mcfg.features) == mcfg and mcfg.features > start.cfg.features):
            raise InputError(f"--init-from '{cfg.init_from}' is a different model config than '{cfg.model}' "
                             "(only a wider version of the same config can start from it)")
        # a wider model starts with the same maps (model.widen_state)
        model.load_state_dict(widen_state(start.state_dict(), model) if widen else start.state_dict())
        if rank == 0:
            log(f"starting from the weights of {cfg.init_from}"
                + (f" (widened {start.cfg.features} -> {mcfg.features} features)" if widen else ""))
    ddp_model = model
    if world > 1:
        ddp_model = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device] if "cuda" in device else None)

    t0, last_ckpt, seen, t_rate = time.time(), time.time(), 0, time.time()
    loss_avg = None
    while step < cfg.steps:
        stop = (cfg.minutes and (time.time() - t0) / 60 >= cfg.minutes) or (cfg.stop_at_step and step >= cfg.stop_at_step)
        if world > 1:           # every rank must stop at the same step, or the others hang in all-reduce
            flag = torch.tensor([float(bool(stop))], device=device)
            torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MAX)
            stop = flag.item() > 0
        if stop:
            break
        model.train()
        first = (step * world + rank) * cfg.batch_size
        idx = _batch_indices(first, cfg.batch_size, N, cfg.seed)
        x = torch.from_numpy(train_set.inputs[idx])
        j = torch.from_numpy(train_set.joints_in[idx])
        if cfg.augment:
            gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + step * world + rank)
            x, j = augment(x, j, gen)
        target = target_maps(j.numpy(), mcfg).to(device)
        for group in opt.param_groups:
            group["lr"] = _lr(cfg, step)
        with torch.autocast(device.split(":")[0], dtype=torch.bfloat16, enabled=use_bf16):
            maps = ddp_model(x.to(device, memory_format=torch.channels_last))
        maps = [m.float() for m in maps]
        loss = stacked_mse(maps, target)
        if cfg.coord_weight > 0:
            loss = loss + cfg.coord_weight * stacked_coord_l1(maps, j.to(device), mcfg.input_size)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        seen += cfg.batch_size * world
        loss_avg = loss.item() if loss_avg is None else 0.98 * loss_avg + 0.02 * loss.item()
        if rank != 0:
            continue
        if step % 50 == 0:
            rate = seen / (time.time() - t_rate)
            log(f"step {step}/{cfg.steps}  loss {loss_avg * 1e3:.3f}e-3  {rate:.1f} img/s  lr {_lr(cfg, step):.2e}")
        if step % cfg.eval_every == 0 or step == cfg.steps:
            v = validate(model, val_set, device)
            hours = (elapsed + time.time() - t0) / 3600
            log(f"  val @ {step}: PA-MPJPE {v['PA-MPJPE']:.3f}  MPJPE {v['MPJPE']:.3f}  PA-PCK3D {v['PA-PCK3D']:.3f}"
                f"  ({hours:.2f} h)")
            with open(out / "log.jsonl", "a") as f:
                f.write(json.dumps({"step": step, "hours": round(hours, 4), "loss": loss_avg, **v}) + "\n")
        if time.time() - last_ckpt > cfg.ckpt_minutes * 60 or (cfg.ckpt_steps and step % cfg.ckpt_steps == 0):
            _save_checkpoint(ckpt_path, model, opt, step, cfg, elapsed + time.time() - t0)
            last_ckpt = time.time()
    if rank == 0:
        _save_checkpoint(ckpt_path, model, opt, step, cfg, elapsed + time.time() - t0)
        card = {"steps": step, "train_hours": round((elapsed + time.time() - t0) / 3600, 3),
                "train_samples": N, "train_config": asdict(cfg)}
        save_model(model, out / "model.safetensors", card)
        log(f"saved {out / 'model.safetensors'} at step {step}")
    return out / "model.safetensors"


class _RunLock:
    """RUN/train.lock: the pid and host of the run training into RUN (O_EXCL). A second run into the same
    folder is refused while that process lives; a dead one's lock (kill -9) is taken over. A lock from
    another host cannot be checked and is refused with the way out (remove it)."""

    def __init__(self, out: Path):
        import socket
        self.path = Path(out) / "train.lock"
        self.made_out = not Path(out).exists()
        Path(out).mkdir(parents=True, exist_ok=True)
        me = f"{os.getpid()} {socket.gethostname()}"
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid, host = self._holder()
                if pid and host and host != socket.gethostname():
                    raise InputError(f"'{self.path}' says a run on {host} (pid {pid}) is training into '{out}': wait "
                                     f"for it, or remove the lock if no such run exists, or choose another --out") from None
                if pid and pid_alive(pid):
                    raise InputError(f"another training run (pid {pid}) is writing '{out}': wait for it, or choose "
                                     "another --out") from None
                self.path.unlink(missing_ok=True)          # stale: its run died
                continue
            with os.fdopen(fd, "w") as f:
                f.write(me)
            return
        raise InputError(f"cannot lock '{out}' ({self.path}): remove it if no training run is writing there")

    def _holder(self) -> tuple[int, str]:
        """(pid, host) in the lock; a lock just created may not hold them yet: read again for a moment."""
        for _ in range(10):
            try:
                pid_s, _, host = self.path.read_text().strip().partition(" ")
                return int(pid_s), host
            except (OSError, ValueError):
                time.sleep(0.1)
        return 0, ""

    def release(self):
        self.path.unlink(missing_ok=True)
        out = self.path.parent
        if self.made_out and out.is_dir() and not any(out.iterdir()):    # nothing written: leave no folder
            out.rmdir()




def _batch_indices(first: int, batch: int, n: int, seed: int) -> np.ndarray:
    """Samples first..first+batch-1 of the endless stream of seeded per-epoch permutations."""
    out = []
    for i in range(first, first + batch):
        epoch, k = divmod(i, n)
        out.append(_permutation(seed, epoch, n)[k])
    return np.array(out)


_perm_cache: dict = {}


def _permutation(seed: int, epoch: int, n: int) -> np.ndarray:
    key = (seed, epoch, n)
    if key not in _perm_cache:
        _perm_cache.clear()
        _perm_cache[key] = np.random.default_rng([seed, epoch]).permutation(n)
    return _perm_cache[key]
