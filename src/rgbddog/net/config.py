"""Network and decoding choices as plain dataclasses and names, importable without torch (the CLI builds
its options from them, and `--help` stays fast).

- `HourglassConfig`: the stacked hourglass (`net.model`); `HourglassConfig.named` gives the shipped
  configurations (paper, cpu_small, cpu_medium).
- `TrainConfig`: the options of a training run (`net.train.train`); `rgbddog train` has one option per
  field (help from the field's metadata), and `TrainConfig.validate` checks them all.
- `DECODER_NAMES`: the heatmap decoders (`net.decode.DECODERS` maps each to its function);
  `DEFAULT_DECODER`, `DEFAULT_SCALES`: what `predict` runs by default (measured in docs/network.md).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..body.skeleton import NUM_JOINTS
from ..errors import InputError

DECODER_NAMES = ("soft", "paper")     # soft: sub-pixel soft-argmax (measured better); paper: argmax + quarter pixel
DEFAULT_DECODER = "soft"
DEFAULT_SCALES = (0.9, 1.0, 1.1)   # the `predict` default scale test-time augmentation (docs/network.md)


@dataclass(frozen=True)
class HourglassConfig:
    stacks: int = 2
    features: int = 256
    depth: int = 4                 # down-samplings inside each hourglass
    input_size: int = 256
    out_maps: int = 3 * NUM_JOINTS
    # how depth enters and how the maps code it (data.targets.depth_input / normalise_joints):
    # "paper": depth / 8 m in, root depth over 8 m and offsets over +-offset_range_mm in the maps;
    # "relative": (depth - median dog depth) and the mask in, every joint over +-offset_range_mm.
    depth_coding: str = "paper"
    offset_range_mm: float = 2000.0
    # what the network sees of the crop (net.infer.prepare_frame, net.train.prepare): "masked": the dog's
    # readings only (the mask cuts); "depth_only": every reading in the crop, floor and props too, the mask
    # only placing the crop and the reference depth, so a segmenter's ragged border matters less;
    # "masked_and_full": both, four channels (the masked pair, then every reading's pair), so the mask is a
    # hint the network may overrule where the readings show a leg it left out
    input: str = "masked"

    INPUTS = ("masked", "depth_only", "masked_and_full")

    @property
    def in_channels(self) -> int:
        if self.depth_coding == "paper":
            return 1
        return 4 if self.input == "masked_and_full" else 2

    @property
    def sees_unmasked(self) -> bool:
        """Whether the input holds readings the mask leaves out (needs shards with the crops before the
        mask cut: "keep_unmasked")."""
        return self.input in ("depth_only", "masked_and_full")

    @staticmethod
    def cpu_small() -> "HourglassConfig":
        """A lighter model for CPU training: 128x128 input, 32x32 maps, 64 features, relative depth
        coding over +-1 m (a 32-pixel map over +-2 m would be 12.5 cm per pixel)."""
        return HourglassConfig(stacks=2, features=64, depth=3, input_size=128, depth_coding="relative",
                               offset_range_mm=1000.0)

    @staticmethod
    def _configs() -> dict:
        medium = replace(HourglassConfig.cpu_small(), features=128)
        return {"paper": HourglassConfig(), "cpu_small": HourglassConfig.cpu_small(), "cpu_medium": medium,
                "cpu_medium_depth": replace(medium, input="depth_only"),
                "cpu_medium_both": replace(medium, input="masked_and_full")}

    @staticmethod
    def named(name: str) -> "HourglassConfig":
        configs = HourglassConfig._configs()
        if name not in configs:
            raise InputError(f"unknown model config '{name}'; choose from {', '.join(configs)}")
        return configs[name]

    @staticmethod
    def name_of(config: "HourglassConfig | dict") -> str | None:
        """The name `named` gives this config (a dataclass or its asdict, e.g. from a checkpoint), or None."""
        from dataclasses import asdict
        try:
            d = asdict(config if isinstance(config, HourglassConfig) else HourglassConfig.from_dict(config))
        except TypeError:                  # keys of no config of ours
            return None
        return next((n for n, c in HourglassConfig._configs().items() if asdict(c) == d), None)

    @staticmethod
    def from_dict(d: dict) -> "HourglassConfig":
        """A config as `asdict` wrote it; fields it predates take their defaults (a file written before
        `input` existed is a "masked" model). Unknown keys: TypeError."""
        return HourglassConfig(**d)

    @property
    def heatmap_size(self) -> int:
        return self.input_size // 4


OPTIMIZERS = ("adam", "rmsprop")


@dataclass(frozen=True)
class TrainConfig:
    """One training run. Each field is a `rgbddog train` option (`batch_size` -> `--batch-size`); its
    help is the field's metadata; fields without a default are required."""
    data: str = field(metadata={"help": "Dataset folder (rgbddog dataset generate)."})
    out: str = field(metadata={"help": "Run folder; rerun with the same folder to resume."})
    model: str = field(default="cpu_small", metadata={
        "help": "Network: paper, cpu_small, cpu_medium, cpu_medium_depth or cpu_medium_both (docs/network.md)."})
    steps: int = field(default=12000, metadata={"help": "Training steps (the length of the cosine schedule)."})
    batch_size: int = field(default=16, metadata={"help": "Samples per step (per process under torchrun)."})
    lr: float = field(default=1e-3, metadata={
        "help": "Peak learning rate (Adam; the paper used RMSprop 2.5e-3 at batch 6: --optimizer rmsprop)."})
    optimizer: str = field(default="adam", metadata={"help": "adam or rmsprop."})
    warmup_steps: int = field(default=200, metadata={"help": "Steps of linear learning-rate warm-up."})
    eval_every: int = field(default=500, metadata={
        "help": "Validate (stderr and RUN/log.jsonl) every this many steps, and at the end."})
    val_every_kth_shard: int = field(default=20, metadata={
        "help": "Validation: every k-th shard of the dataset, left out of training."})
    val_samples: int = field(default=400, metadata={"help": "Validation samples (at most)."})
    ckpt_minutes: float = field(default=3.0, metadata={
        "help": "Write RUN/ckpt.pt this often (minutes), and at the end."})
    ckpt_steps: int = field(default=0, metadata={
        "help": "> 0: also write RUN/ckpt.pt every this many steps (0 = by --ckpt-minutes only)."})
    minutes: float = field(default=0.0, metadata={
        "help": "> 0: stop (with a checkpoint) after this long; rerun to go on (0 = no limit)."})
    stop_at_step: int = field(default=0, metadata={
        "help": "> 0: stop (with a checkpoint) at this step; rerun to go on (cluster time limits)."})
    augment: bool = field(default=True, metadata={
        "help": "Augment the batches: crop scale/shift, mirroring, depth noise, dropped pixels, an occluding square."})
    mask_augment: float = field(default=0.0, metadata={
        "help": "Probability (0-1) that a sample's mask is degraded as segmenters make them: eroded or dilated "
                "1-2 px, holes, paw pixels near the floor lost, a tail tip or lower leg lost, a strip of floor "
                "added (0 = the renderer's exact masks). For a depth_only model (the mask only places the crop): "
                "the reference depth moved by ~3 cm with this probability. Either way, for a model that sees "
                "every reading, also walls behind the dog and the crop placed by a segmenter's box."})
    depth_flip: float = field(default=0.0, metadata={
        "help": "Probability (0-1) that a sample's coarse depth order is reversed, its outline kept "
                "(net.train.flip_depth_order: a dog seen from behind becomes one seen from the front, left and "
                "right swapped), so that the outline alone cannot tell front from back (0 = off; masked "
                "relative-coded models only)."})
    coord_weight: float = field(default=0.0, metadata={
        "help": "> 0: add this x the local soft-argmax L1 (map pixels) to the heatmap MSE (0 = the paper's loss)."})
    init_from: str = field(default="", metadata={
        "help": "Weights to start a new run from (fine-tuning; the schedule starts at step 0); "
                "ignored once RUN/ckpt.pt exists."})
    seed: int = field(default=0, metadata={"help": "Seed of the weights, the batch order and the augmentation."})
    device: str = field(default="auto", metadata={"help": "auto (CUDA if present), cpu, cuda, cuda:N or mps."})
    bf16: bool = field(default=True, metadata={
        "help": "bf16 autocast where the device has fast bf16 (CUDA; CPUs with AMX/AVX512-BF16: 2.5x)."})
    threads: int = field(default=0, metadata={"help": "torch CPU threads (0 = torch's default)."})

    def validate(self) -> "TrainConfig":
        """Raise InputError (one line: the option and the fix) for the first unusable value; return self."""
        _require(Path(self.data).is_dir(),
                 f"--data '{self.data}' is not a folder: give a dataset written by 'rgbddog dataset generate'")
        _require(self.out != "" and not Path(self.out).is_file(),
                 f"--out '{self.out}' is not a folder name: give a run folder (a new one, or one to resume)")
        try:
            HourglassConfig.named(self.model)
        except InputError as e:
            raise InputError(f"--model: {e}") from None
        _require(self.steps >= 1, f"--steps must be 1 or more (got {self.steps})")
        _require(self.batch_size >= 1, f"--batch-size must be 1 or more (got {self.batch_size})")
        _require(self.lr > 0 and math.isfinite(self.lr), f"--lr must be a number > 0, e.g. 1e-3 (got {self.lr})")
        _require(self.optimizer in OPTIMIZERS,
                 f"--optimizer must be one of {', '.join(OPTIMIZERS)} (got '{self.optimizer}')")
        _require(self.warmup_steps >= 0, f"--warmup-steps must be 0 or more (got {self.warmup_steps})")
        _require(self.eval_every >= 1, f"--eval-every must be 1 or more (got {self.eval_every})")
        _require(self.val_every_kth_shard >= 2, f"--val-every-kth-shard must be 2 or more (got "
                 f"{self.val_every_kth_shard}; 1 would leave no shard for training)")
        _require(self.val_samples >= 1, f"--val-samples must be 1 or more (got {self.val_samples})")
        _require(self.ckpt_minutes >= 0, f"--ckpt-minutes must be 0 or more (got {self.ckpt_minutes})")
        _require(self.ckpt_steps >= 0, f"--ckpt-steps must be 0 (off) or more (got {self.ckpt_steps})")
        _require(self.minutes >= 0, f"--minutes must be 0 (no limit) or more (got {self.minutes})")
        _require(self.stop_at_step >= 0, f"--stop-at-step must be 0 (no stop) or more (got {self.stop_at_step})")
        _require(0 <= self.mask_augment <= 1,
                 f"--mask-augment must be a probability from 0 (off) to 1 (got {self.mask_augment})")
        _require(0 <= self.depth_flip <= 1,
                 f"--depth-flip must be a probability from 0 (off) to 1 (got {self.depth_flip})")
        mcfg = HourglassConfig.named(self.model)
        _require(self.depth_flip == 0 or (mcfg.depth_coding == "relative" and mcfg.input == "masked"),
                 f"--depth-flip needs a masked, relative-coded model (cpu_small, cpu_medium); '{self.model}' "
                 "is not: leave --depth-flip out")
        _require(self.coord_weight >= 0 and math.isfinite(self.coord_weight),
                 f"--coord-weight must be 0 (off) or more (got {self.coord_weight})")
        # a resumed run ignores init_from, so it need not still exist then
        _require(self.init_from == "" or Path(self.init_from).is_file() or (Path(self.out) / "ckpt.pt").is_file(),
                 f"--init-from '{self.init_from}' is not a file: give a model.safetensors or ckpt.pt, or leave it out")
        _require(self.seed >= 0, f"--seed must be 0 or more (got {self.seed})")
        check_device(self.device)
        _require(self.threads >= 0, f"--threads must be 0 (torch's default) or more (got {self.threads})")
        return self


#: what --device takes (train and predict)
DEVICE_PATTERN = r"auto|cpu|mps|cuda(:\d+)?"


def check_device(device: str) -> str:
    """A one-line InputError unless `device` is auto, cpu, cuda, cuda:N or mps; returns it."""
    if not isinstance(device, str) or re.fullmatch(DEVICE_PATTERN, device) is None:
        raise InputError(f"--device '{device}' is not a device: use auto, cpu, cuda, cuda:N or mps")
    return device


def _require(ok: bool, message: str):
    if not ok:
        raise InputError(message)
