"""Train the shipped pose prior: the training capture clips retargeted to training dogs, plus every
generated action, mirrored, near-duplicates removed, subsampled, fitted (H-GPLVM, issue 6).

    .venv/bin/python scripts/train_prior.py PATH/TO/ai4animation-dog --out src/rgbddog/assets/rgbddog_prior.npz

The test clips (dog_run01, dog_walk03) and test dogs (configs/test_cpu.json) are left out, so the
ablation on the test split measures the prior on motion and dogs it never saw. Retargeted motions are
cached under --work (one npz per clip and dog), so a killed run resumes where it stopped.
"""
import argparse
import functools
import json
import time
from pathlib import Path

import numpy as np

from rgbddog.body.dog import make_dog
from rgbddog.body.params import load_params, random_params
from rgbddog.files import atomic_savez
from rgbddog.motion.generate import ACTIONS, ActionSpec, generate
from rgbddog.motion.mocap import load_joint_positions
from rgbddog.motion.retarget import retarget_capture
from rgbddog.prior.pose_prior import build_prior, pose_rows_from_motions, read_back_error_mm, save_prior
from rgbddog.body.motion import Motion

TRAIN_CLIPS = ("dog_run00", "dog_run02", "dog_walk00", "dog_walk01", "dog_walk02", "dog_walk04", "dog_walk09")
DOGS = ("beagle", "labrador", "dachshund", "great_dane", "random:3")


@functools.cache
def dog_of(name):
    return make_dog(random_params(int(name.split(":")[1])) if name.startswith("random:") else load_params(name))


def cached_motion(path: Path, make) -> Motion:
    if not path.is_file():
        m = make()
        atomic_savez(path, offsets=m.offsets, quats=m.quats, root_pos=m.root_pos, translations=m.translations,
                     frame_time=np.array(m.frame_time))
    with np.load(path, allow_pickle=False) as f:
        return Motion(f["offsets"], f["quats"], f["root_pos"], f["translations"], float(f["frame_time"]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mocap_dir")
    ap.add_argument("--out", default="src/rgbddog/assets/rgbddog_prior.npz")
    ap.add_argument("--work", default="runs/prior_motions")
    ap.add_argument("--max-poses", type=int, default=600)
    ap.add_argument("--iters", type=int, default=300)
    ap.add_argument("--seconds", type=float, default=4.0, help="length of each generated action")
    ap.add_argument("--dims", type=int, nargs=3, default=(3, 3, 3), help="latent sizes: leaf, legs node, root")
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    motions = []
    for i, clip in enumerate(TRAIN_CLIPS):       # each clip on one dog, the dogs in turn
        name = DOGS[i % len(DOGS)]

        def make(clip=clip, name=name):
            return retarget_capture(load_joint_positions(Path(args.mocap_dir) / f"{clip}_joint_pos.txt"), dog_of(name))[0]
        motions.append(cached_motion(work / f"{clip}__{name.replace(':', '')}.npz", make))
        print(f"[{time.time() - t0:5.0f} s] capture {clip} on {name}: {motions[-1].num_frames} frames", flush=True)
    for j, action in enumerate(ACTIONS):
        for k, name in enumerate(DOGS[:3]):
            def make(action=action, name=name, seed=10 * j + k):
                return generate(dog_of(name), ActionSpec(action, args.seconds, seed=seed))[0]
            motions.append(cached_motion(work / f"{action}__{name.replace(':', '')}.npz", make))
        print(f"[{time.time() - t0:5.0f} s] action {action} on {', '.join(DOGS[:3])}", flush=True)
    frames = sum(m.num_frames for m in motions)
    quats, trans = pose_rows_from_motions(motions, mirror=True)
    print(f"{frames} frames, {2 * frames} with mirrors -> {len(quats)} distinct poses", flush=True)
    t1 = time.time()
    prior = build_prior(quats, trans, args.max_poses, args.iters, dims=tuple(args.dims),
                        progress=lambda k, n, loss: k % 50 == 0 and print(f"  iter {k}/{n} loss {loss:.1f}", flush=True))
    fit_s = time.time() - t1
    save_prior(prior, args.out)
    beagle = dog_of("beagle").offsets
    read_back = {"through_the_root": round(read_back_error_mm(prior, beagle), 1),
                 "from_the_leaves": round(read_back_error_mm(prior, beagle, from_leaves=True), 1), "skeleton": "beagle"}
    meta = {"clips": TRAIN_CLIPS, "dogs": DOGS, "actions": ACTIONS, "frames": frames, "distinct_poses": len(quats),
            "poses_fitted": len(prior.rows), "iters": args.iters, "latent_dims": list(args.dims), "fit_seconds": round(fit_s, 1),
            "training_poses_read_back_mm": read_back}
    Path(args.out).with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"wrote {args.out}: {json.dumps(meta)}")


if __name__ == "__main__":
    main()
