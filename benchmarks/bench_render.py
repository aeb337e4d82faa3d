"""Depth rendering speed: our numba z-buffer against Embree ray casting (trimesh + embreex).

    .venv/bin/python benchmarks/bench_render.py [--frames 60]
    (Embree is optional: pip install embreex; skipped when missing)

Scene: a trotting labrador (5,084 vertices) on a floor, Kinect v2 512x424,
camera 3 m away. Prints ms per frame for skinning, rasterising, PNG encoding,
and Embree's ray casting of the same frame, and the depth agreement.
"""
import argparse
import time

import numpy as np

from rgbddog.body.dog import make_dog
from rgbddog.body.kinematics import forward_kinematics, linear_blend_skinning
from rgbddog.body.params import preset
from rgbddog.motion.generate import ActionSpec, generate
from rgbddog.camera import KINECT_V2, orbit_pose
from rgbddog.render.noise import apply_kinect_v2
from rgbddog.render.scene import render_depth
from rgbddog.io.recording import depth_png, mask_png


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    args = ap.parse_args()
    dog = make_dog(preset("labrador"))
    motion, _ = generate(dog, ActionSpec("trot", seconds=args.frames / 60.0))
    cam = KINECT_V2
    R, t = orbit_pose(motion.root_pos.mean(0), 0.0, 90.0, 15.0, 3.0)
    _, T = forward_kinematics(motion.offsets, motion.quats, motion.root_pos, motion.translations)
    render_depth(dog.neutral_vertices, dog.faces, cam, R, t)   # compile numba once
    times = {"skin": 0.0, "raster": 0.0, "noise": 0.0, "png": 0.0}
    rng = np.random.default_rng(0)
    last = None
    for k in range(motion.num_frames):
        s = time.perf_counter()
        verts = linear_blend_skinning(dog.vertices_common, dog.weights, T[k:k + 1], dog.rest_joints)[0]
        times["skin"] += time.perf_counter() - s
        s = time.perf_counter()
        depth, mask = render_depth(verts, dog.faces, cam, R, t)
        times["raster"] += time.perf_counter() - s
        s = time.perf_counter()
        noisy = apply_kinect_v2(depth, cam.fx, cam.fy, cam.cx, cam.cy, rng)
        times["noise"] += time.perf_counter() - s
        s = time.perf_counter()
        depth_png(noisy), mask_png(mask)
        times["png"] += time.perf_counter() - s
        last = (verts, depth, mask)
    n = motion.num_frames
    total = sum(times.values())
    print(f"z-buffer (numba): skin {1e3 * times['skin'] / n:.2f} ms, raster {1e3 * times['raster'] / n:.2f} ms, "
          f"kinect_v2 noise {1e3 * times['noise'] / n:.2f} ms, png {1e3 * times['png'] / n:.2f} ms per frame "
          f"-> {n / total:.1f} frames/s on one core")
    verts, depth, mask = last
    render_depth(verts, dog.faces, cam, R, t, structured_light=True)     # compile
    s = time.perf_counter()
    for _ in range(5):
        render_depth(verts, dog.faces, cam, R, t, structured_light=True)
    print(f"structured-light sensor (dot pattern, block matching, shadows): {1e3 * (time.perf_counter() - s) / 5:.0f} ms per frame")
    try:
        import trimesh
        from trimesh.ray.ray_pyembree import RayMeshIntersector
    except Exception as e:  # noqa: BLE001 - optional dependency
        print(f"embree: not available ({e.__class__.__name__}); pip install embreex to compare")
        return
    verts, depth, mask = last
    mesh = trimesh.Trimesh(verts @ R.T + t, dog.faces, process=False)
    u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    dirs = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u, dtype=float)], -1).reshape(-1, 3)
    origins = np.zeros_like(dirs)
    inter = RayMeshIntersector(mesh)
    reps = 10
    s = time.perf_counter()
    for _ in range(reps):
        loc, ray_idx, _ = inter.intersects_location(origins, dirs, multiple_hits=False)
    el = (time.perf_counter() - s) / reps
    ray_depth = np.zeros(len(dirs))
    ray_depth[ray_idx] = loc[:, 2]
    ray_depth = ray_depth.reshape(cam.height, cam.width)
    both = mask & (ray_depth > 0)
    print(f"embree ray casting (dog only, {len(dirs)} rays): {1e3 * el:.2f} ms per frame; "
          f"depth agreement on the dog: median |diff| {1e3 * np.median(np.abs(ray_depth[both] - depth[both])):.3f} mm, "
          f"silhouette IoU {both.sum() / (mask | (ray_depth > 0)).sum():.4f}")


if __name__ == "__main__":
    main()
