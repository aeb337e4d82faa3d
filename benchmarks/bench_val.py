"""A training run's own validation for any models: the samples `rgbddog train` validates on (every k-th
shard of the data set, `--val-samples` of them drawn with `--seed`), through `net.train.validate`
(soft decoder, one scale, no flip; PA-MPJPE / MPJPE in head units, PA-PCK 3D). So a model from before a
run (the one it started from, the shipped one) gets the figure the run's log reports at each step.

    .venv/bin/python benchmarks/bench_val.py --data data/train_external --models A.safetensors RUN/ckpt.pt
"""
import argparse

import torch

from rgbddog.data.dataset import load_split
from rgbddog.net.model import load_model
from rgbddog.net.train import prepare, validate, validation_indices


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--models", nargs="+", required=True)
    ap.add_argument("--val-every-kth-shard", type=int, default=20)
    ap.add_argument("--val-samples", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    for path in args.models:
        model = load_model(path)
        arrays = load_split(args.data, "train", unmasked=model.cfg.sees_unmasked)
        idx = validation_indices(arrays["shard"], args.val_every_kth_shard, args.val_samples, args.seed)
        val = prepare({k: v[idx] for k, v in arrays.items()}, model.cfg)
        r = validate(model, val, "cpu")
        print(f"{path}: PA-MPJPE {r['PA-MPJPE']:.3f}  MPJPE {r['MPJPE']:.3f}  PA-PCK3D {r['PA-PCK3D']:.3f} "
              f"({len(idx)} samples)", flush=True)


if __name__ == "__main__":
    main()
