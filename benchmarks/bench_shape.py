"""Dog meshes and the PCA shape model, measured.

    .venv/bin/python benchmarks/bench_shape.py [--k 4] [--random 20]

1. Every preset and N random dogs: shared topology, watertight, volume, withers height.
2. Leave-one-preset-out: build the model from the other presets, fit the first
   k coefficients to the held-out dog's bone lengths, and report the mean joint
   error (mm) of the neutral skeleton, the joint error when the held-out dog's
   own neutral rotations are used (shape only; the paper's "solved pose" rows
   also solve pose), and the mean vertex error of the neutral mesh.
"""
import argparse
import time

import numpy as np
import trimesh

from rgbddog.body.dog import Dog, make_dog, measure_withers_height
from rgbddog.body.params import PRESET_NAMES, preset, random_params
from rgbddog.body.shape_model import build_shape_model


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--k", type=int, default=4)
    ap.add_argument("--random", type=int, default=20)
    args = ap.parse_args()

    t = time.perf_counter()
    presets = [make_dog(preset(n)) for n in PRESET_NAMES]
    randoms = [make_dog(random_params(s)) for s in range(args.random)]
    print(f"built {len(presets)} presets + {len(randoms)} random dogs in {time.perf_counter() - t:.1f} s")
    faces = presets[0].faces
    closed = 0
    for d in presets + randoms:
        m = trimesh.Trimesh(d.neutral_vertices, d.faces, process=False)
        assert np.array_equal(d.faces, faces)
        closed += bool(m.is_watertight and m.volume > 0)
    print(f"topology: {len(presets[0].vertices_common)} vertices, {len(faces)} faces, shared by all; "
          f"watertight with positive volume: {closed}/{len(presets) + len(randoms)}")
    heights = [measure_withers_height(d.neutral_vertices, d.neutral_joints) for d in presets]
    print(f"preset withers height on the mesh: {min(heights):.3f} .. {max(heights):.3f} m")

    rows = []
    for i, d in enumerate(presets):
        model = build_shape_model([x for j, x in enumerate(presets) if j != i])
        f = model.dog(model.fit_bone_lengths(d.bone_lengths, k=args.k))
        shape_only = Dog("x", f.offsets, d.neutral_quats, f.vertices_common, f.faces, f.weights)
        e_joint = np.linalg.norm(f.neutral_joints - d.neutral_joints, axis=1).mean()
        e_shape = np.linalg.norm(shape_only.neutral_joints - d.neutral_joints, axis=1).mean()
        e_mesh = np.linalg.norm(f.neutral_vertices - d.neutral_vertices, axis=1).mean()
        e_bone = np.abs(f.bone_lengths - d.bone_lengths).mean()
        rows.append((e_joint, e_shape, e_mesh, e_bone))
        print(f"  {d.name:16s} joints {1e3 * e_joint:6.1f}  joints(own stance) {1e3 * e_shape:6.1f}  "
              f"mesh {1e3 * e_mesh:6.1f}  bone length {1e3 * e_bone:5.1f} mm")
    m = 1e3 * np.mean(rows, axis=0)
    print(f"leave-one-preset-out, k={args.k}, mean over {len(presets)} dogs: joints {m[0]:.1f} mm, "
          f"joints with own stance {m[1]:.1f} mm, mesh {m[2]:.1f} mm, bone length {m[3]:.1f} mm")


if __name__ == "__main__":
    main()
