"""The fast refinement for the real-time profile (issue 18): accuracy and ms/frame against the network
and the H-GPLVM refinement, on the validation set (where settings are chosen) and the test split.

    .venv/bin/python benchmarks/bench_fast.py [--val data/val_cpu] [--test data/test_cpu] [--grid] [--prior]
        [--val30 DIR --test30 DIR]  [--cache out/bench_fast]

The network runs once per split and pass set (1 pass; flip = 2 passes; flip + 3 scales = 6, predict's
default), all with the side check, and its joints are kept in --cache (npz) for the reruns. Each (shard,
camera) is one sequence of one dog, motion and viewpoint (val: every 2nd shard, about 11 frames at 4 fps;
test: every 3rd shard, about 9 frames). Rows: the network; `fast` (refine.fast.fast_refine, batch, per
sequence) and `fast online` (refine.fast.FastRefiner, frame at a time); with --prior the H-GPLVM fit
(prior only, no mesh) at a few step counts, guard + blend as predict. --grid prints the validation
search over FastConfig. --val30/--test30: 30 fps datasets (out/bench_fast/val30.json, test30.json made
from configs/val_cpu.json and test_cpu.json: 2 cameras, 1.5 s, frame_step 2) for the temporal smoothing.
Speed: ms/frame of each refinement over the split (per sequence, as above), and of fast_refine on one
300-frame sequence and FastRefiner.step (a live recording).
"""
import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from bench_network import network_joints  # noqa: E402

from rgbddog.data.dataset import load_split  # noqa: E402
from rgbddog.eval.metrics import metrics_3d  # noqa: E402
from rgbddog.files import atomic_savez  # noqa: E402
from rgbddog.net.config import DEFAULT_SCALES  # noqa: E402
from rgbddog.net.infer import camera_joints  # noqa: E402
from rgbddog.refine.fast import FastConfig, FastRefiner, fast_refine  # noqa: E402

PASSES = {"p1": (False, (1.0,)), "p2": (True, (1.0,)), "p6": (True, DEFAULT_SCALES)}
PASS_NAMES = {"p1": "1 pass", "p2": "flip (2)", "p6": "flip+3 scales (6)"}


def network_cache(path: str, every: int, cache: Path, name: str, passes=tuple(PASSES)) -> dict:
    """A split's ground truth and the network's joints per pass set, from the cache or computed (and cached).
    -> gt (N, 43, 3), seq (N,), intrinsics (N, 4), frame (N,), dog (N,), and per pass set
    '<p>_cam' (N, 43, 3) m, '<p>_uv' (N, 43, 2), '<p>_score' (N, 43); frames of a sequence contiguous, in order."""
    file = cache / f"net_{name}.npz"
    if file.is_file():
        with np.load(file) as z:
            out = {k: z[k] for k in z.files}
        if all(f"{p}_cam" in out for p in passes):
            return out
    from rgbddog.net.model import load_model
    from rgbddog.shipped import network_path
    model = load_model(str(network_path()))
    arrays = load_split(path, split="test", every=every)
    seq = arrays["shard"] * 100 + arrays["camera"]
    order = np.lexsort((arrays["frame"], seq))
    arrays = {k: v[order] for k, v in arrays.items()}
    out = {"gt": arrays["joints_cam"], "seq": seq[order], "intrinsics": arrays["intrinsics"], "frame": arrays["frame"],
           "dog": arrays["dog"].astype(str)}
    for p in passes:
        flip, scales = PASSES[p]
        j_in, score, s, _ = network_joints(model, arrays, False, flip=flip, scales=scales)
        out[p + "_cam"], out[p + "_uv"], out[p + "_score"] = camera_joints(j_in, score, s.crop, s.ref_depth,
                                                                           s.intrinsics, model.cfg)
    atomic_savez(file, **out)
    return out


def sequences(d: dict):
    return [np.flatnonzero(d["seq"] == s) for s in np.unique(d["seq"])]


def accuracy(pred, gt) -> tuple[float, float]:
    m = metrics_3d(pred, gt)
    return m["PA-MPJPE"]["All"], m["PA-PCK3D"]["All"]


def sequence_dogs(d: dict, p: str) -> list:
    """Per sequence the dog predict would use (`sequence.choose_dog`'s estimate from the network's bones)."""
    from rgbddog.refine.sequence import choose_dog
    from rgbddog.shipped import shape_model_path
    return [choose_dog("estimate", d[p + "_cam"][idx], shape_model_path())[0] for idx in sequences(d)]


def run_fast(d: dict, p: str, cfg: FastConfig, fps: float, online: bool = False, dogs=None, shape_model=None):
    """-> (refined joints (N, 43, 3), ms/frame) for every sequence of the split. dogs: per sequence, for the
    pose fit (its basis built here and timed: predict builds one per recording); None: bone lengths only,
    or online with a shape_model: FastRefiner estimates the dog itself after its first UPDATE_ALWAYS frames."""
    from rgbddog.refine.fast import shipped_pose_basis
    cam, score = d[p + "_cam"], d[p + "_score"]
    out = np.empty_like(cam)
    if dogs is None and shape_model is None:
        cfg = replace(cfg, pose_components=0)
    t0 = time.perf_counter()
    for k, idx in enumerate(sequences(d)):
        dog = None if dogs is None else dogs[k]
        if online:
            r = FastRefiner(cfg, fps, dog=dog, shape_model=shape_model)
            out[idx] = np.stack([r.step(cam[i], score[i]) for i in idx])
        else:
            basis = shipped_pose_basis(dog, cfg.pose_components) if dog is not None and cfg.pose_components else None
            out[idx] = fast_refine(cam[idx], score[idx], cfg, fps, dog=dog, basis=basis)
    return out, 1000 * (time.perf_counter() - t0) / len(cam)


def run_prior(d: dict, p: str, fit_cfg, prior, shape_model):
    """The H-GPLVM fit (shape estimated per sequence, no mesh) + predict's guard and blend -> (joints, ms/frame)."""
    from rgbddog.refine.fit import PriorFitter, bad_frames
    from rgbddog.refine.sequence import combine_with_network
    from rgbddog.refine.shape import estimate_dog
    cam, uv = d[p + "_cam"], d[p + "_uv"]
    out = np.empty_like(cam)
    t0 = time.perf_counter()
    for idx in sequences(d):
        dog, _ = estimate_dog(shape_model, cam[idx], ~bad_frames(cam[idx]))
        res = PriorFitter(prior, dog, fit_cfg).fit(cam[idx], uv[idx], d["intrinsics"][idx[0]])
        out[idx] = combine_with_network(res, cam[idx], dog)[0]
    return out, 1000 * (time.perf_counter() - t0) / len(cam)


def long_sequence_ms(d: dict, p: str, cfg: FastConfig, frames: int = 300, dog=None) -> tuple[float, float]:
    """ms/frame of fast_refine on one sequence of `frames` frames (a sequence tiled, as 30 fps: smoothing
    included) and of FastRefiner.step."""
    idx = sequences(d)[0]
    reps = np.resize(idx, frames)
    cam, score = d[p + "_cam"][reps], d[p + "_score"][reps]
    fast_refine(cam, score, cfg, 30.0, dog=dog)
    t0 = time.perf_counter()
    for _ in range(5):
        fast_refine(cam, score, cfg, 30.0, dog=dog)             # pose basis included
    batch = 1000 * (time.perf_counter() - t0) / (5 * frames)
    r = FastRefiner(cfg, 30.0, dog=dog)
    t0 = time.perf_counter()
    for j, s in zip(cam, score):
        r.step(j, s)
    return batch, 1000 * (time.perf_counter() - t0) / frames


def grid(d: dict, p: str, fps: float):
    """Validation search over FastConfig (one change at a time from the default, then a few pairs)."""
    base = FastConfig()
    net = accuracy(d[p + "_cam"], d["gt"])
    print(f"\n{PASS_NAMES[p]}: network {net[0]:.4f} / {net[1]:.4f}")
    trials = [("default", base)]
    trials += [(f"iters {n}", replace(base, iters=n)) for n in (1, 3, 5, 20, 40)]
    trials += [(f"stiffness {s}", replace(base, stiffness=s)) for s in (0.25, 0.5, 0.75)]
    trials += [(f"confidence_power {c}", replace(base, confidence_power=c)) for c in (0.0, 0.5, 2.0, 4.0)]
    trials += [(f"score_floor {f}", replace(base, score_floor=f)) for f in (0.01, 0.2)]
    trials += [("not symmetric", replace(base, symmetric=False))]
    for label, cfg in trials:
        a = accuracy(run_fast(d, p, cfg, fps)[0], d["gt"])
        print(f"  lengths only, {label:28s} {a[0]:.4f} / {a[1]:.4f}", flush=True)
    dogs = sequence_dogs(d, p)
    trials = [("default", base)] + [(f"pose_components {k}", replace(base, pose_components=k)) for k in (10, 30)]
    trials += [(f"pose_noise_m {n}", replace(base, pose_noise_m=n)) for n in (0.035, 0.055, 0.065)]
    trials += [("pose_iters 2", replace(base, pose_iters=2)), ("pose_iters 8", replace(base, pose_iters=8)),
               ("pose, no length projection", replace(base, iters=0))]
    for label, cfg in trials:
        a = accuracy(run_fast(d, p, cfg, fps, dogs=dogs)[0], d["gt"])
        print(f"  pose + lengths, {label:28s} {a[0]:.4f} / {a[1]:.4f}", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--val", default="data/val_cpu")
    ap.add_argument("--val-every", type=int, default=2)
    ap.add_argument("--test", default="data/test_cpu")
    ap.add_argument("--test-every", type=int, default=3)
    ap.add_argument("--val30", help="a 30 fps validation dataset (temporal smoothing)")
    ap.add_argument("--test30", help="a 30 fps test dataset")
    ap.add_argument("--cache", default="out/bench_fast")
    ap.add_argument("--grid", action="store_true", help="the validation search over FastConfig")
    ap.add_argument("--prior", action="store_true", help="also the H-GPLVM fit with few steps")
    ap.add_argument("--smooth", nargs="*", type=float, default=[0.0, 0.02, 0.033, 0.05, 0.1],
                    help="smooth_s values tried on the 30 fps sets")
    args = ap.parse_args()
    torch.set_num_threads(2)
    cache = Path(args.cache)
    splits = {"val": network_cache(args.val, args.val_every, cache, "val"),
              "test": network_cache(args.test, args.test_every, cache, "test")}
    for name, d in splits.items():
        print(f"{name}: {len(d['gt'])} frames in {len(np.unique(d['seq']))} sequences, dogs {sorted(set(d['dog']))}")
    cfg = FastConfig()
    if args.grid:
        for p in ("p1", "p2"):
            grid(splits["val"], p, 4.0)
    from rgbddog.body.shape_model import ShapeModel
    from rgbddog.shipped import shape_model_path
    shape_model = ShapeModel.load(shape_model_path())
    rows = []
    for p in ("p1", "p2", "p6"):
        row = {"variant": "network", "passes": PASS_NAMES[p], "ms": 0.0}
        for name, d in splits.items():
            row[name] = accuracy(d[p + "_cam"], d["gt"])
        rows.append(row)
        dogs = {name: sequence_dogs(d, p) for name, d in splits.items()}
        for label, online, with_dog in (("lengths", False, False), ("lengths online", True, False),
                                        ("pose + lengths (default)", False, True),
                                        ("pose + lengths online, dog given", True, True)):
            row = {"variant": label, "passes": PASS_NAMES[p]}
            for name, d in splits.items():
                out, ms = run_fast(d, p, cfg, 4.0, online, dogs[name] if with_dog else None)
                row[name], row["ms"] = accuracy(out, d["gt"]), ms
            rows.append(row)
            print(row, flush=True)
    if args.prior:
        from rgbddog.body.shape_model import ShapeModel
        from rgbddog.prior.pose_prior import load_prior
        from rgbddog.refine.config import FitConfig
        from rgbddog.shipped import prior_path, shape_model_path
        prior, shape_model = load_prior(prior_path()), ShapeModel.load(shape_model_path())
        for label, fc in (("prior 50+40+80 steps (predict's)", FitConfig()),
                          ("prior 10 cand., 5+10 steps", FitConfig(candidates=10, iters_root=5, iters_leaves=10)),
                          ("prior 50 cand., 10+20 steps", FitConfig(iters_root=10, iters_leaves=20))):
            for p in ("p1", "p2"):
                row = {"variant": label + " + blend", "passes": PASS_NAMES[p]}
                for name, d in splits.items():
                    out, ms = run_prior(d, p, fc, prior, shape_model)
                    row[name], row["ms"] = accuracy(out, d["gt"]), ms
                rows.append(row)
                print(row, flush=True)
    print("\n| variant | passes | val PA-MPJPE / PA-PCK 3D | test PA-MPJPE / PA-PCK 3D | refinement ms/frame |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['variant']} | {r['passes']} | {r['val'][0]:.3f} / {r['val'][1]:.3f} | "
              f"{r['test'][0]:.3f} / {r['test'][1]:.3f} | {r['ms']:.2f} |")
    for p in ("p1", "p2"):
        for dog in (None, sequence_dogs(splits["test"], p)[0]):
            batch, step = long_sequence_ms(splits["test"], p, cfg if dog else replace(cfg, pose_components=0), dog=dog)
            print(f"{PASS_NAMES[p]} {'pose + lengths' if dog else 'lengths'}: fast_refine on one 300-frame sequence "
                  f"{batch:.3f} ms/frame; FastRefiner.step {step:.3f} ms/frame")
    if args.val30 and args.test30:
        s30 = {"val30": network_cache(args.val30, 1, cache, "val30", ("p1", "p2")),
               "test30": network_cache(args.test30, 1, cache, "test30", ("p1", "p2"))}
        print("\n30 fps sets: smooth_s (s) -> PA-MPJPE / PA-PCK 3D; batch (Gaussian; pose fit with the estimated dog) "
              "and online (exponential; the dog estimated after its first 30 frames)")
        for p in ("p1", "p2"):
            for name, d in s30.items():
                net = accuracy(d[p + "_cam"], d["gt"])
                dogs = sequence_dogs(d, p)
                print(f"{name} {PASS_NAMES[p]} ({len(d['gt'])} frames, {len(np.unique(d['seq']))} sequences): "
                      f"network {net[0]:.4f} / {net[1]:.4f}")
                for sm in args.smooth:
                    c = replace(cfg, smooth_s=sm)
                    b = accuracy(run_fast(d, p, c, 30.0, dogs=dogs)[0], d["gt"])
                    o = accuracy(run_fast(d, p, c, 30.0, online=True, shape_model=shape_model)[0], d["gt"])
                    print(f"  smooth_s {sm:5.3f}: batch {b[0]:.4f} / {b[1]:.4f}   online {o[0]:.4f} / {o[1]:.4f}", flush=True)


if __name__ == "__main__":
    main()
