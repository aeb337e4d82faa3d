"""Round trip of the network targets: true joints -> crop + depth coding -> heatmaps ->
decoding -> camera-space joints. Errors come from the representation alone: the paper's
(256 crop, 64x64 maps, depth over 8 m / +-2 m) and the shipped CPU model's (128 crop,
32x32 maps, depth relative to the dog's median over +-1 m), each with both decoders.

    .venv/bin/python benchmarks/bench_targets.py [--frames 40]
"""
import argparse

import numpy as np

from rgbddog.body.dog import make_dog
from rgbddog.body.kinematics import forward_kinematics, linear_blend_skinning
from rgbddog.body.params import preset
from rgbddog.data.targets import (crop_image, crop_transform, denormalise_joints, heatmaps, normalise_joints,
                                  reference_depth)
from rgbddog.net.decode import DECODERS
from rgbddog.motion.generate import ActionSpec, generate
from rgbddog.camera import KINECT_V2 as cam, orbit_pose, project
from rgbddog.render.scene import render_depth


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    # (label, crop size, quantise as the paper's floor, offset range mm, relative coding)
    variants = [("paper: 256/64, floor(J/4), 8 m / +-2 m", 256, True, 2000.0, False),
                ("paper coding, exact position", 256, False, 2000.0, False),
                ("paper coding at 128/32", 128, False, 2000.0, False),
                ("relative +-1 m at 128/32 (cpu_small)", 128, False, 1000.0, True)]
    rows = {(v[0], d): [] for v in variants for d in DECODERS}
    for dog_name in ("beagle", "great_dane"):
        dog = make_dog(preset(dog_name))
        motion, _ = generate(dog, ActionSpec("trot", seconds=args.frames / 60))
        joints, T = forward_kinematics(motion.offsets, motion.quats, motion.root_pos, motion.translations)
        for k in range(motion.num_frames):
            verts = linear_blend_skinning(dog.vertices_common, dog.weights, T[k:k + 1], dog.rest_joints)[0]
            R, t = orbit_pose(verts.mean(0), 0.0, rng.uniform(0, 360), rng.uniform(5, 45), rng.uniform(1.5, 4.0))
            depth, mask = render_depth(verts, dog.faces, cam, R, t, floor=False)
            jc = joints[k] @ R.T + t
            uv = project(jc, cam)
            for label, size, q, rng_mm, relative in variants:
                tf = crop_transform(mask, size)
                ref = reference_depth(crop_image(depth, mask, tf), crop_image(mask.astype(float), mask, tf) > 0) \
                    if relative else None
                j = normalise_joints(uv, jc[:, 2], tf, offset_range_mm=rng_mm, ref_depth_m=ref)
                maps = heatmaps(j, size, size // 4, quantise=q)[None]
                for dname, decode in DECODERS.items():
                    dec, _ = decode(maps, size)
                    back, uv_b = denormalise_joints(dec[0], tf, cam.fx, cam.fy, cam.cx, cam.cy, offset_range_mm=rng_mm,
                                                    ref_depth_m=ref)
                    rows[(label, dname)].append((1e3 * np.linalg.norm(back - jc, axis=1).mean(),
                                                 np.linalg.norm(uv_b - uv, axis=1).mean(),
                                                 1e3 * np.abs(back[:, 2] - jc[:, 2]).mean()))
    for (label, dname), r in rows.items():
        a = np.array(r)
        print(f"{label:42s} {dname:5s}: 3D {a[:, 0].mean():5.1f} mm, 2D {a[:, 1].mean():.2f} px (full image), "
              f"depth {a[:, 2].mean():5.1f} mm  over {len(a)} frames")


if __name__ == "__main__":
    main()
