"""Ablation of the refinement stage on the test split (issue 6), in the paper's table layout.

    .venv/bin/python benchmarks/bench_refine.py --test-data DATA_DIR [--every 3] [--variants ...]

Each (shard, camera) of the test dataset is one sequence (about 12 frames at 4 fps of one unseen dog
doing one motion from one viewpoint). The network (soft decoder + flip + 3 scales + side check, as `rgbddog predict`) runs on
clean crops and on crops with one random 75/256 square occluded (as bench_network.py); then each
variant refines its joints:
  prior          H-GPLVM fit, shape estimated from the sequence's predicted bones (unknown dog), batch
  prior:known    the same with the dog's true shape
  prior:t        batched with the temporal term coupling neighbouring frames
  prior:warm     frames in order, warm-started from the previous one
  prior:warm+t   warm start and the temporal term (to the previous frame's fit)
  prior:noswap   without the left/right leg exchange check
  prior:now2     W1 alone (without the bone-length weights W2)
  prior+mesh     prior fit, then mesh-to-cloud alignment (all matches, Method 3 repeats)
  prior+mesh:t   the same with the temporal term (rgbddog predict's default)
  prior+mesh:mutual  mutual matches only (Method 5)
Options combine with '+': prior+mesh:t+known. --speed also times warm-started frames alone.
Each variant without 'known' is also scored as `rgbddog predict` outputs it ('+blend': the guard and
the blend with the network's joints, refine.sequence.combine_with_network), with the number of sequences
it makes more than 5% worse than the network.
Prints the tables, ms/frame of each variant, and the relative change of PA-MPJPE against the network;
with --list-worst, the sequences the blend makes more than 5% worse (dog, motion, how the dog is seen,
the network, the fit alone and the blend).
--no-flip and --scales set the network's passes as predict's options of the same names (profiles).
"""
import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from bench_network import network_joints, view_of  # noqa: E402

from rgbddog.body.dog import make_dog  # noqa: E402
from rgbddog.body.shape_model import ShapeModel  # noqa: E402
from rgbddog.shipped import network_path, prior_path, shape_model_path  # noqa: E402
from rgbddog.data.dataset import _dog_params, load_split  # noqa: E402
from rgbddog.eval.metrics import format_table, metrics_3d  # noqa: E402
from rgbddog.net.config import DEFAULT_SCALES  # noqa: E402
from rgbddog.net.infer import camera_joints  # noqa: E402
from rgbddog.net.model import load_model  # noqa: E402
from rgbddog.prior.pose_prior import load_prior  # noqa: E402
from rgbddog.refine.config import FitConfig  # noqa: E402
from rgbddog.refine.fit import PriorFitter, bad_frames  # noqa: E402
from rgbddog.refine.mesh_align import depth_cloud  # noqa: E402
from rgbddog.refine.sequence import combine_with_network  # noqa: E402
from rgbddog.refine.shape import SHAPE_COEFFS, estimate_dog  # noqa: E402

VARIANTS = ("prior", "prior:known", "prior:t", "prior:warm", "prior:warm+t", "prior:noswap", "prior+mesh",
            "prior+mesh:t", "prior+mesh:mutual", "prior+mesh:t+known")


def network(model, arrays, occluded, flip=True, scales=DEFAULT_SCALES):
    j_in, score, s, inputs = network_joints(model, arrays, occluded, flip=flip, scales=scales)
    cam, uv, _ = camera_joints(j_in, score, s.crop, s.ref_depth, s.intrinsics, model.cfg)  # predict's default
    # the dog's readings in the crop (the occluder removes depth pixels too): the mask channel; a depth_only
    # input has none (its second channel is every reading, floor too), so the renderer's mask and the readings
    mask = inputs[:, 1 if model.cfg.in_channels > 1 else 0] > 0
    if model.cfg.input == "depth_only":
        mask &= np.unpackbits(s.mask_bits, axis=-1, count=inputs.shape[-1]).astype(bool)
    return cam, uv, mask, s


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--test-data", required=True)
    ap.add_argument("--model", default=str(network_path()))
    ap.add_argument("--prior", default=str(prior_path()))
    ap.add_argument("--shape-model", default=str(shape_model_path()))
    ap.add_argument("--every", type=int, default=3, help="every k-th shard")
    ap.add_argument("--split", default="test", help="test, or train with --data of the training set and --every 20 "
                    "for its validation shards (where the refinement's settings were chosen)")
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS))
    ap.add_argument("--occluded-variants", nargs="*", default=["prior", "prior+mesh"])
    ap.add_argument("--shape-k", type=int, default=SHAPE_COEFFS, help="shape coefficients fitted to the bones")
    ap.add_argument("--lambda-2d", type=float, default=FitConfig.lambda_2d)
    ap.add_argument("--temporal", type=float, default=0.5)
    ap.add_argument("--iters-warm", type=int, default=FitConfig.iters_warm)
    ap.add_argument("--speed", action="store_true", help="time warm-started frames (sequence minus its cold first frame)")
    ap.add_argument("--no-flip", action="store_true", help="the network without the mirrored pass (predict --no-flip)")
    ap.add_argument("--scales", default=",".join(f"{v:g}" for v in DEFAULT_SCALES), help="crop zooms (predict --scales)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads")
    ap.add_argument("--list-worst", action="store_true", help="list the sequences the blend makes > 5%% worse")
    args = ap.parse_args()
    scales = tuple(float(v) for v in args.scales.split(","))
    torch.set_num_threads(args.threads)
    model = load_model(args.model)
    prior = load_prior(args.prior)
    shape_model = ShapeModel.load(args.shape_model)
    arrays = load_split(args.test_data, split=args.split, every=args.every, unmasked=model.cfg.sees_unmasked)
    seq = arrays["shard"] * 100 + arrays["camera"]
    order = np.lexsort((arrays["frame"], seq))               # sequences contiguous, frames in order
    arrays = {k: v[order] for k, v in arrays.items()}
    seq = seq[order]
    gt = arrays["joints_cam"]
    dogs, motions = arrays["dog"].astype(str), arrays["motion"].astype(str)
    print(f"{args.split}: {len(gt)} frames in {len(np.unique(seq))} sequences, dogs {sorted(set(dogs))}")
    known = {d: make_dog(_dog_params(d)) for d in sorted(set(dogs))}
    base = FitConfig(lambda_2d=args.lambda_2d, iters_warm=args.iters_warm)
    rows, summary = [], []
    for occluded in (False, True):
        cam_pred, uv_pred, mask, s = network(model, arrays, occluded, not args.no_flip, scales)
        tag = " occl." if occluded else ""
        t_net = metrics_3d(cam_pred, gt)
        rows.append(("all test", "CNN" + tag, t_net))
        variants = args.variants if not occluded else [v for v in args.variants if v in args.occluded_variants]
        for var in variants:
            mode, _, opt = var.partition(":")
            opts = set(opt.split("+"))
            cfg = replace(base, warm_start="warm" in opts, temporal=args.temporal if "t" in opts else 0.0,
                          mesh_mutual="mutual" in opts, leg_swap_check="noswap" not in opts,
                          bone_weights="now2" not in opts)
            out = np.full_like(cam_pred, np.nan)
            combined = np.full_like(cam_pred, np.nan)          # what predict outputs: guard + blend
            flagged = np.zeros(len(gt), bool)
            t0 = time.perf_counter()
            for sq in np.unique(seq):
                idx = np.flatnonzero(seq == sq)
                fr = arrays["intrinsics"][idx[0]]
                if "known" in opts:
                    dog = known[dogs[idx[0]]]
                else:
                    dog, _ = estimate_dog(shape_model, cam_pred[idx], ~bad_frames(cam_pred[idx]), k=args.shape_k)
                clouds = None
                if mode == "prior+mesh":
                    clouds = [depth_cloud(arrays["depth"][i] / 1000.0, mask[i], fr, crop=arrays["crop"][i]) for i in idx]
                res = PriorFitter(prior, dog, cfg).fit(cam_pred[idx], uv_pred[idx], fr, clouds=clouds)
                out[idx] = res.joints_cam
                combined[idx] = combine_with_network(res, cam_pred[idx], dog)[0]
                flagged[idx] = res.flagged
            ms = 1000 * (time.perf_counter() - t0) / len(gt)
            ok = ~flagged
            t = metrics_3d(out[ok], gt[ok])
            rows.append(("all test", var + tag, t))
            change = 100 * (t["PA-MPJPE"]["All"] / metrics_3d(cam_pred[ok], gt[ok])["PA-MPJPE"]["All"] - 1)
            summary.append(f"{var + tag:24s} {ms:7.1f} ms/frame  PA-MPJPE All {t['PA-MPJPE']['All']:.3f} "
                           f"({change:+.1f}% vs network)  flagged {flagged.sum()}")
            print(summary[-1], flush=True)
            if "known" not in opts:
                t = metrics_3d(combined[ok], gt[ok])
                rows.append(("all test", var + "+blend" + tag, t))
                per_seq = [metrics_3d(combined[seq == sq], gt[seq == sq])["PA-MPJPE"]["All"]
                           / metrics_3d(cam_pred[seq == sq], gt[seq == sq])["PA-MPJPE"]["All"] - 1 for sq in np.unique(seq)]
                summary.append(f"{var + '+blend' + tag:24s}             PA-MPJPE All {t['PA-MPJPE']['All']:.3f} "
                               f"PA-PCK 3D {t['PA-PCK3D']['All']:.3f}; sequences > 5% worse than the network: "
                               f"{sum(w > 0.05 for w in per_seq)} of {len(per_seq)} (worst {100 * max(per_seq):+.1f}%)")
                print(summary[-1], flush=True)
                if args.list_worst:
                    for sq, w in sorted(zip(np.unique(seq), per_seq), key=lambda p: -p[1]):
                        if w <= 0.05:
                            break
                        sel = seq == sq
                        i = np.flatnonzero(sel)[0]
                        views = view_of(gt[sel])
                        pa = [metrics_3d(j[sel], gt[sel])["PA-MPJPE"]["All"] for j in (cam_pred, out, combined)]
                        print(f"    {100 * w:+6.1f}%  shard {arrays['shard'][i]} camera {arrays['camera'][i]}  "
                              f"{dogs[i]} {motions[i]}  {sel.sum()} frames, seen "
                              f"{'/'.join(sorted(set(views)))}  network {pa[0]:.3f} fit {pa[1]:.3f} blend {pa[2]:.3f}"
                              f"  flagged {flagged[sel].sum()}", flush=True)
    print(format_table(rows))
    print("\n".join(summary))
    if args.speed:
        cfg = replace(base, warm_start=True, temporal=0.0)
        t_all = t_first = 0.0
        n = 0
        for sq in np.unique(seq)[:8]:
            idx = np.flatnonzero(seq == sq)
            dog, _ = estimate_dog(shape_model, cam_pred[idx], ~bad_frames(cam_pred[idx]), k=args.shape_k)
            fitter = PriorFitter(prior, dog, cfg)
            fr = arrays["intrinsics"][idx[0]]
            t0 = time.perf_counter()
            fitter.fit(cam_pred[idx[:1]], uv_pred[idx[:1]], fr)
            t1 = time.perf_counter()
            fitter.fit(cam_pred[idx], uv_pred[idx], fr)
            t_first += t1 - t0
            t_all += time.perf_counter() - t1
            n += len(idx) - 1
        print(f"warm start: {1000 * (t_all - t_first) / n:.1f} ms per warm-started frame "
              f"(first frame cold {1000 * t_first / 8:.0f} ms), {cfg.iters_warm} iterations")


if __name__ == "__main__":
    main()
