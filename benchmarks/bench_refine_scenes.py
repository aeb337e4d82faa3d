"""The default refinement against the network alone on sequences as they come: a dog trotting or running
through the view (in view whole for a few frames only), a dog walking out of view and back, and the
clutter scenes' walks (render.clutter, our renderer, Kinect v2 noise, 15 fps, every frame).

    .venv/bin/python benchmarks/bench_refine_scenes.py [--scenes run_beagle,in_out,...] [--auto]

Per sequence: PA-MPJPE (head units, all joints) of `rgbddog.predict` with refine none and with the
default refinement (best profile), on the frames both keep, the masks given (the true silhouettes; --auto:
predict finds them itself); the change, the frames the guard gave back to the network and the frames
flagged (and why, counted). Issue 16: the refinement may never be more than 5% worse than the network.
"""
import argparse
import time
from collections import Counter

import numpy as np

from rgbddog import predict
from rgbddog.eval.metrics import joint_errors_3d
from rgbddog.render.clutter import SCENES, SceneSpec, render_clutter

# fast runs through the view: the camera 2-2.5 m from the path sees ~3 m of it, the dog covers 8-12 m
RUNS = (
    SceneSpec("run_beagle", "beagle", 3.0, 3.0, 15.0, 2.2, ("wall",), "a beagle trotting through the view", "trot"),
    SceneSpec("run_labrador", "labrador", 3.0, 4.0, 20.0, 2.5, (), "a labrador running through the view", "trot"),
    SceneSpec("run_corgi", "corgi", 3.0, 2.5, 25.0, 2.0, ("box", "wall"), "a corgi trotting past a box", "trot"),
    SceneSpec("turn_sharp", "border_collie", 4.0, 2.0, 20.0, 2.6, (), "a collie trotting, turning sharply", "turn_sharp"),
)
ALL = {s.name: s for s in RUNS + SCENES}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", default=",".join(s.name for s in RUNS) + ",in_out,chair,open")
    ap.add_argument("--auto", action="store_true", help="predict finds the masks itself")
    args = ap.parse_args()
    rows = []
    for name in args.scenes.split(","):
        t0 = time.time()
        scene = render_clutter(ALL[name])
        masks = None if args.auto else scene["masks"]
        shows = scene["masks"].sum((1, 2)) >= 200
        depth = scene["depth"].astype(np.float32)
        net = predict(depth, scene["cam"], masks, refine="none")
        ref = predict(depth, scene["cam"], masks)
        both = sorted(set(net.frames.tolist()) & set(ref.frames.tolist()) & set(np.flatnonzero(shows).tolist()))
        pick = lambda p: [list(p.frames).index(k) for k in both]
        gt = scene["joints"][both]
        e_net = float(joint_errors_3d(net.joints3d[pick(net)], gt)["pa"].mean())
        e_ref = float(joint_errors_3d(ref.joints3d[pick(ref)], gt)["pa"].mean())
        flagged = [r for r, f in zip(ref.flag_reasons, ref.flagged) if f]
        reasons = Counter(part.split(" (")[0].split(":")[0] for r in flagged for part in r.split("; "))
        fell_back = sum("refinement far from the network" in r for r in flagged)
        rows.append((name, len(both), int(shows.sum()), e_net, e_ref, int(ref.flagged.sum()), fell_back))
        print(f"{name}: {ALL[name].note}; {len(both)} frames (dog in view in {int(shows.sum())} of {len(depth)}); "
              f"network {e_net:.3f}, refined {e_ref:.3f} ({100 * (e_ref / e_net - 1):+.1f}%); flagged "
              f"{int(ref.flagged.sum())} {dict(reasons)}; {time.time() - t0:.0f} s", flush=True)
    print("\n| sequence | frames | network | refined | change | flagged | guard fell back |\n|---|---|---|---|---|---|---|")
    for name, n, _, en, er, fl, fb in rows:
        print(f"| {name} | {n} | {en:.3f} | {er:.3f} | {100 * (er / en - 1):+.1f}% | {fl} | {fb} |")


if __name__ == "__main__":
    main()
