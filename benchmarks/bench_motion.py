"""Motion: retargeting accuracy on every capture clip, foot quality, generated actions.

    .venv/bin/python benchmarks/bench_motion.py PATH/TO/ai4animation-dog [--presets labrador,dachshund]
        [--skip-generated] [--clips dog_walk00,...]

For each clip: solve it on the captured dog's own proportions, then carry it
to each preset (the time for a preset includes the solve); print mean/max error on the mapped joints (mm; for presets against the
capture scaled by the hip-height ratio), per group, the mean angle between
mapped bones (deg, proportion-free), foot skating (mm per planted toe-frame),
floor penetration (mm) and seconds. Then near-duplicate removal (threshold
0.1, with mirrored poses) on the imported motion, and every generated action
for two dogs.
"""
import argparse
import time
from pathlib import Path

import numpy as np

from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset
from rgbddog.motion.generate import ACTIONS, ActionSpec, generate
from rgbddog.motion.mocap import load_joint_positions
from rgbddog.motion.poseset import mirror_quats, remove_near_duplicates
from rgbddog.motion.retarget import TOES, contacts, foot_skating, retarget_solution, solve_capture


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mocap_dir")
    ap.add_argument("--presets", default="labrador,dachshund")
    ap.add_argument("--clips", default=None)
    ap.add_argument("--skip-generated", action="store_true")
    ap.add_argument("--skip-clips", action="store_true")
    args = ap.parse_args()
    files = sorted(Path(args.mocap_dir).glob("*_joint_pos.txt"))
    if args.clips:
        files = [f for f in files if f.name.replace("_joint_pos.txt", "") in args.clips.split(",")]
    if args.skip_clips:
        files = []
    targets = [("captured", None)] + [(n, make_dog(preset(n))) for n in args.presets.split(",")]
    totals = {n: [] for n, _ in targets}
    kept_frac = []
    for f in files:
        pos = load_joint_positions(f)
        t = time.perf_counter()
        sol = solve_capture(pos)
        solve_time = time.perf_counter() - t
        for name, dog in targets:
            t = time.perf_counter()
            motion, r, _ = retarget_solution(sol, dog)
            el = time.perf_counter() - t + solve_time
            g = r.group_mean_mm
            totals[name].append((r.mean_mm, r.max_mm, g["Head"], g["Body"], g["Tail"], r.bone_angle_deg,
                                 r.skating_mm, r.penetration_mm, r.frames, el))
            print(f"{f.stem[:-10]:12s} {name:10s} frames {r.frames:5d}  mean {r.mean_mm:6.1f}  max {r.max_mm:6.1f}  "
                  f"head {g['Head']:6.1f} body {g['Body']:6.1f} tail {g['Tail']:6.1f} mm  bones {r.bone_angle_deg:5.1f} deg  "
                  f"skate {r.skating_mm:5.2f}  floor {r.penetration_mm:5.1f} mm  {el:6.1f} s", flush=True)
            if name == "captured":
                q = np.concatenate([motion.quats, mirror_quats(motion.quats)])
                kept_frac.append((len(remove_near_duplicates(q, 0.1)), len(q)))
    if files:
        summarise(totals, kept_frac)
    if args.skip_generated:
        return
    print("\ngenerated actions (4 s each):")
    for name in ("beagle", "great_dane"):
        dog = make_dog(preset(name))
        for action in ACTIONS:
            t = time.perf_counter()
            m, _ = generate(dog, ActionSpec(action, seconds=4.0))
            el = time.perf_counter() - t
            joints = m.joints()
            toes = joints[:, list(TOES)]
            planted = contacts(toes, 60)
            print(f"  {name:10s} {action:12s} skate {foot_skating(toes, planted):5.2f} mm/frame  "
                  f"floor {max(0.0, -1e3 * joints[..., 1].min()):5.1f} mm  planted {100 * planted.mean():3.0f}%  {el:5.1f} s",
                  flush=True)


def summarise(totals, kept_frac):
    print("\nframe-weighted means over all clips:")
    for name, rows in totals.items():
        a = np.array(rows)
        w = a[:, 8] / a[:, 8].sum()
        m = (a * w[:, None]).sum(0)
        print(f"  {name:10s} mean {m[0]:.1f} mm (max over clips {a[:, 1].max():.1f}); head {m[2]:.1f} body {m[3]:.1f} "
              f"tail {m[4]:.1f} mm; bones {m[5]:.1f} deg; skating {m[6]:.2f} mm/frame; floor {a[:, 7].max():.1f} mm worst; "
              f"{a[:, 9].sum() / a[:, 8].sum() * 1000:.1f} ms/frame")
    k = np.array(kept_frac)
    print(f"near-duplicate removal (0.1, with mirrors): kept {k[:, 0].sum()} of {k[:, 1].sum()} "
          f"({100 * (1 - k[:, 0].sum() / k[:, 1].sum()):.0f}% removed; per clip {100 * (1 - k[:, 0] / k[:, 1]).min():.0f}"
          f"-{100 * (1 - k[:, 0] / k[:, 1]).max():.0f}%)")


if __name__ == "__main__":
    main()
