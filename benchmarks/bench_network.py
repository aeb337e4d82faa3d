"""Accuracy and speed of the pose network.

    .venv/bin/python benchmarks/bench_network.py --test-data DATA_DIR [--model FILE] [--default-only] [--speed] [--train-speed]

Accuracy: the network alone on a test dataset (rgbddog dataset generate --config configs/test_cpu.json),
both decoders, by dog and by motion, in the paper's layout; with the flip average and the left/right
side check; with those and the scale average (`predict`'s default); also with one random occluding
square of 75/256 of the crop (the supplementary's robustness test).
Speed: inference frames/s at batch 1 and 16 (network + decoding, one pass and `predict`'s default
test-time augmentation); training images/s of the model configs.
"""
import argparse
import time

import numpy as np
import torch

from rgbddog.shipped import network_path
from rgbddog.data.dataset import load_split
from rgbddog.eval.metrics import body_forward, format_table, metrics_2d, metrics_3d, turned_round
from rgbddog.net.decode import DECODERS
from rgbddog.net.config import HourglassConfig
from rgbddog.net.model import StackedHourglass, load_model, stacked_mse
from rgbddog.net.config import DEFAULT_SCALES
from rgbddog.net.infer import camera_joints, predict_joints, predict_maps
from rgbddog.net.train import prepare


def occlude(inputs: np.ndarray, rng, side_frac=75 / 256) -> np.ndarray:
    """One square (zero = no reading) centred on a random dog pixel of each crop."""
    x = inputs.copy()
    S = x.shape[-1]
    side = int(round(side_frac * S))
    for k in range(len(x)):
        rows, cols = np.nonzero(x[k, -1] > 0)
        if len(rows) == 0:
            continue
        i = rng.integers(len(rows))
        r0, c0 = max(0, rows[i] - side // 2), max(0, cols[i] - side // 2)
        x[k, :, r0:r0 + side, c0:c0 + side] = 0.0
    return x


def network_joints(model, arrays, occluded: bool, decoder="soft", flip=False, scales=(1.0,)):
    """Shard arrays -> (decoded input-pixel joints, scores, Samples, network inputs), optionally with the
    occluding square."""
    s = prepare(arrays, model.cfg)
    inputs = occlude(s.inputs, np.random.default_rng(0)) if occluded else s.inputs
    j_in, score = predict_joints(model, inputs, decoder, flip, scales)
    return j_in, score, s, inputs


def accuracy(model, arrays, occluded: bool, decoder="soft", flip=False, scales=(1.0,), side_check=False):
    """-> (camera joints, pixels, Samples, dog pixels per sample)."""
    j_in, score, s, _ = network_joints(model, arrays, occluded, decoder, flip, scales)
    cam, uv, _ = camera_joints(j_in, score, s.crop, s.ref_depth, s.intrinsics, model.cfg, side_check)
    area = arrays["mask"].sum((1, 2)) / arrays["crop"][:, 0] ** 2          # dog pixels in the full image
    return cam, uv, s, area


VIEWS = ("side", "front", "behind")


def view_of(joints_cam: np.ndarray) -> np.ndarray:
    """(N, 43, 3) true camera-frame joints -> (N,) 'front' / 'side' / 'behind': how the dog is seen, by the
    angle between its body's forward axis (hips -> shoulders) and the camera's viewing axis (+z, OpenCV):
    within 45 degrees of +z it faces away (seen from behind), of -z it faces the camera."""
    cos = body_forward(joints_cam)[:, 2]
    return np.where(cos > np.sqrt(0.5), "behind", np.where(cos < -np.sqrt(0.5), "front", "side"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--test-data", required=False)
    ap.add_argument("--model", default=str(network_path()))
    ap.add_argument("--every", type=int, default=1, help="use every k-th shard of the test data")
    ap.add_argument("--speed", action="store_true")
    ap.add_argument("--train-speed", action="store_true")
    ap.add_argument("--default-only", action="store_true",
                    help="accuracy of predict's default network only (soft, flip, 3 scales, side check): 6 of the 17 passes")
    args = ap.parse_args()
    model = load_model(args.model)
    if args.test_data:
        arrays = load_split(args.test_data, every=args.every, unmasked=model.cfg.sees_unmasked)
        dogs, motions = arrays["dog"].astype(str), arrays["motion"].astype(str)
        print(f"test set: {len(dogs)} samples, dogs {sorted(set(dogs))}, motions {sorted(set(motions))}")
        # (decoder, occluded, flip, scales, side check); `default` is predict's
        default = ("soft", False, True, DEFAULT_SCALES, True)
        runs = (default,) if args.default_only else (
            ("paper", False, False, (1.0,), False), ("soft", False, False, (1.0,), False),
            ("soft", False, True, (1.0,), True), default, ("soft", True, False, (1.0,), False),
            ("soft", True) + default[2:])
        for dec, occluded, flip, scales, side in runs:
            cam, uv, s, area = accuracy(model, arrays, occluded, dec, flip, scales, side)
            groups = [("all test", np.ones(len(dogs), bool))]
            if (dec, occluded, flip, scales, side) == default:
                groups += [(d, dogs == d) for d in sorted(set(dogs))]
                groups += [(f"[{m}]", motions == m) for m in sorted(set(motions))]
                views = view_of(s.joints_cam)
                groups += [(f"<{v}>", views == v) for v in VIEWS]
                turned = turned_round(cam, s.joints_cam)
                print("turned round (predicted body > 90 degrees from the true one): " + ", ".join(
                    f"{v} {turned[views == v].mean():.3f} of {(views == v).sum()}" for v in VIEWS
                    if (views == v).any()) + f"; all {turned.mean():.3f}")
            method = (f"CNN {dec}" + (" occl." if occluded else "") + (" +flip" if flip else "")
                      + (f" +{len(scales)} scales" if len(scales) > 1 else "") + (" +side" if side else ""))
            rows = [(label, method, metrics_3d(cam[sel], s.joints_cam[sel]) | metrics_2d(uv[sel], s.uv[sel], area[sel]))
                    for label, sel in groups]
            print(format_table(rows))
            print(flush=True)
    if args.speed:
        S = model.cfg.input_size
        for batch in (1, 16):
            x = np.random.default_rng(0).random((batch, model.cfg.in_channels, S, S)).astype(np.float32)
            for bf16 in (False, True):
                predict_maps(model, x, bf16=bf16)
                t = time.perf_counter()
                n = 0
                while time.perf_counter() - t < 5.0:
                    DECODERS["soft"](predict_maps(model, x, bf16=bf16), S)
                    n += batch
                print(f"inference batch {batch:2d} {'bf16' if bf16 else 'fp32'}: "
                      f"{n / (time.perf_counter() - t):6.1f} frames/s (network + soft decoding)")
            t = time.perf_counter()
            n = 0
            while time.perf_counter() - t < 5.0:
                predict_joints(model, x, "soft", True, DEFAULT_SCALES)
                n += batch
            print(f"inference batch {batch:2d} bf16: {n / (time.perf_counter() - t):6.1f} frames/s "
                  f"(predict's default: flip + {len(DEFAULT_SCALES)} scales, {2 * len(DEFAULT_SCALES)} passes)")
    if args.train_speed:
        for name in ("cpu_small", "cpu_medium", "paper"):
            cfg = HourglassConfig.named(name)
            for bf16 in (False, True):
                m = StackedHourglass(cfg).to(memory_format=torch.channels_last)
                opt = torch.optim.Adam(m.parameters())
                B = 16 if name != "paper" else 6
                x = torch.rand(B, cfg.in_channels, cfg.input_size, cfg.input_size).to(memory_format=torch.channels_last)
                tg = torch.rand(B, 129, cfg.heatmap_size, cfg.heatmap_size)
                times = []
                for _ in range(4):
                    t = time.perf_counter()
                    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                        out = m(x)
                    loss = stacked_mse([o.float() for o in out], tg)
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    times.append(time.perf_counter() - t)
                print(f"training {name:10s} {'bf16' if bf16 else 'fp32'} batch {B:2d}: "
                      f"{B / np.median(times[1:]):6.1f} images/s ({sum(p.numel() for p in m.parameters()) / 1e6:.2f}M params)")


if __name__ == "__main__":
    main()
