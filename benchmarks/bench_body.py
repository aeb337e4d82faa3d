"""FK + LBS time per frame for one dog, numpy and torch, batch 1 and 64; dog build time.

    .venv/bin/python benchmarks/bench_body.py
Prints one line per figure. Poses are random (the timing does not depend on them).
"""
import platform
import time

import numpy as np
import torch

from rgbddog.body.dog import make_dog
from rgbddog.body.kinematics import (forward_kinematics, forward_kinematics_torch, linear_blend_skinning,
                                     linear_blend_skinning_torch)
from rgbddog.body.params import preset
from rgbddog.body.rotations import axis_angle_to_quat


def best_of(fn, repeats):
    fn()  # warm up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), float(np.median(times))


def main():
    t = time.perf_counter()
    dog = make_dog(preset("labrador"))
    build = time.perf_counter() - t
    print(f"machine: {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"threads {torch.get_num_threads()}")
    print(f"make_dog(labrador): {build:.2f} s  ({len(dog.vertices_common)} vertices, {len(dog.faces)} faces)")
    rng = np.random.default_rng(0)
    for B in (1, 64):
        q = axis_angle_to_quat(rng.normal(0, 0.3, (B, 43, 3)))
        root = rng.normal(0, 1, (B, 3))

        def np_fk():
            return forward_kinematics(dog.offsets, q, root)

        def np_fk_lbs():
            _, T = forward_kinematics(dog.offsets, q, root)
            return linear_blend_skinning(dog.vertices_common, dog.weights, T, dog.rest_joints)

        off_t, q_t, root_t = torch.tensor(dog.offsets), torch.tensor(q), torch.tensor(root)
        v_t, w_t, r_t = (torch.tensor(a) for a in (dog.vertices_common, dog.weights, dog.rest_joints))

        @torch.no_grad()
        def t_fk():
            return forward_kinematics_torch(off_t, q_t, root_t)

        @torch.no_grad()
        def t_fk_lbs():
            _, T = forward_kinematics_torch(off_t, q_t, root_t)
            return linear_blend_skinning_torch(v_t, w_t, T, r_t)

        for name, fn in (("numpy FK", np_fk), ("numpy FK+LBS", np_fk_lbs),
                         ("torch FK", t_fk), ("torch FK+LBS", t_fk_lbs)):
            lo, med = best_of(fn, 20 if B == 1 else 5)
            print(f"batch {B:3d}  {name:14s} {1e3 * med / B:8.3f} ms/frame  (median of call {1e3 * med:.2f} ms, best {1e3 * lo:.2f} ms)")


if __name__ == "__main__":
    main()
