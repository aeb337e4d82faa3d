"""Build the bundled demo motion: a held-out capture clip (not in the training set) retargeted to a
held-out breed, subsampled to 10 fps, written as samples/<dog>_<clip>.bvh.

    .venv/bin/python scripts/make_demo_sample.py PATH/TO/ai4animation-dog [--dog corgi --clip dog_walk03]

The capture is CC BY-NC 4.0 (Zhang, Starke, Komura, Saito, SIGGRAPH 2018): see samples/README.md.
"""
import argparse
from dataclasses import replace
from pathlib import Path

from rgbddog.body.dog import make_dog
from rgbddog.body.params import load_params
from rgbddog.io.bvh import write_bvh
from rgbddog.motion.mocap import load_joint_positions
from rgbddog.motion.retarget import retarget_capture


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mocap_dir")
    ap.add_argument("--dog", default="corgi")
    ap.add_argument("--clip", default="dog_walk03")
    ap.add_argument("--step", type=int, default=6, help="keep every k-th 60 fps frame")
    ap.add_argument("--seconds", type=float, default=4.0)
    args = ap.parse_args()
    positions = load_joint_positions(Path(args.mocap_dir) / f"{args.clip}_joint_pos.txt")
    positions = positions[:int(args.seconds * 60)]
    motion, _, _ = retarget_capture(positions, make_dog(load_params(args.dog)))
    k = args.step
    motion = replace(motion, quats=motion.quats[::k], root_pos=motion.root_pos[::k],
                     translations=motion.translations[::k], frame_time=motion.frame_time * k)
    out = Path("samples") / f"{args.dog}_{args.clip.replace('dog_', '')}.bvh"
    write_bvh(out, motion)
    print(f"wrote {out} ({motion.quats.shape[0]} frames at {1 / motion.frame_time:.0f} fps)")


if __name__ == "__main__":
    main()
