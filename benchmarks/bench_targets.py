"""Round trip of the network targets: true joints -> crop + depth coding -> heatmaps ->
argmax decoding -> camera-space joints. Errors come from the paper's representation
alone (64x64 maps, depth coded into 256 levels over 8 m / +-2 m).

    .venv/bin/python benchmarks/bench_targets.py [--frames 40]
"""
import argparse

import numpy as np

from rgbddog.body.dog import make_dog
from rgbddog.body.kinematics import forward_kinematics, linear_blend_skinning
from rgbddog.body.params import preset
from rgbddog.data.targets import crop_transform, decode_argmax, denormalise_joints, heatmaps, normalise_joints
from rgbddog.motion.generate import ActionSpec, generate
from rgbddog.render.camera import KINECT_V2 as cam, orbit_pose, project
from rgbddog.render.scene import render_depth


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows = {False: [], True: []}
    for dog_name in ("beagle", "great_dane"):
        dog = make_dog(preset(dog_name))
        motion, _ = generate(dog, ActionSpec("trot", seconds=args.frames / 60))
        joints, T = forward_kinematics(motion.offsets, motion.quats, motion.root_pos, motion.translations)
        for k in range(motion.num_frames):
            verts = linear_blend_skinning(dog.vertices_common, dog.weights, T[k:k + 1], dog.rest_joints)[0]
            R, t = orbit_pose(verts.mean(0), 0.0, rng.uniform(0, 360), rng.uniform(5, 45), rng.uniform(1.5, 4.0))
            _, mask = render_depth(verts, dog.faces, cam, R, t, floor=False)
            jc = joints[k] @ R.T + t
            uv = project(jc, cam)
            tf = crop_transform(mask)
            j256 = normalise_joints(uv, jc[:, 2], tf)
            for q in (False, True):
                dec, _ = decode_argmax(heatmaps(j256, quantise=q))
                back, uv_b = denormalise_joints(dec, tf, cam.fx, cam.fy, cam.cx, cam.cy)
                rows[q].append((1e3 * np.linalg.norm(back - jc, axis=1).mean(),
                                np.linalg.norm(uv_b - uv, axis=1).mean(), 1e3 * np.abs(back[:, 2] - jc[:, 2]).mean()))
    for q, name in ((False, "drawn at the exact position (ours)"), (True, "floor(J256/4) as the paper")):
        a = np.array(rows[q])
        print(f"{name:36s}: 3D {a[:, 0].mean():5.1f} mm, 2D {a[:, 1].mean():.2f} px (full image), depth {a[:, 2].mean():5.1f} mm"
              f"  over {len(a)} frames")


if __name__ == "__main__":
    main()
