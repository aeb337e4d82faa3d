"""Does Blender read our skeleton.bvh as we mean it? Bone heads after Blender's BVH import vs joints3d.csv.

Runs under a Python that has `bpy` (Blender as a module, PyPI), NOT the project's venv, and does not import
rgbddog: the check is independent of our BVH writer and reader. It reads a `rgbddog predict` folder:

- skeleton.bvh   (written in the frame of frame.json, y up, metres),
- joints3d.csv   (the refined joints, camera frame, metres; columns NAME_x, NAME_y, NAME_z, ..., flagged),
- frame.json     ("cam_to_world": the (4, 4) camera -> BVH-frame map).

Blender's importer is run twice on an empty scene (`read_factory_settings(use_empty=True)`):

- axes "none":    axis_forward='Y', axis_up='Z' -> axis_conversion is the identity, Blender world = BVH frame;
- axes "default": axis_forward='-Z', axis_up='Y' (the importer's defaults: BVH y up -> Blender z up), undone
                  here with the inverse of that map: BVH (x, y, z) = Blender (x, z, -y).

Both with global_scale=1, rotate_mode='NATIVE' (the file's Euler order), use_fps_scale=False (one BVH frame
per scene frame) and update_scene_fps=True. For each frame, each pose bone's head in world space
(arm.matrix_world @ pbone.head) is mapped back to the BVH frame, then to the camera frame with frame.json,
and compared with joints3d.csv by joint name (Blender makes one bone per BVH joint, head at the joint).

    scripts/check_bvh_blender.sh [PRED_DIR]           # makes a bpy venv, runs this
    BPY_PYTHON benchmarks/bench_bvh_blender.py PRED_DIR [--fps 10] [--tol-mm 1]

Prints max / mean error (mm) per frame and overall, the worst joints, Blender's scene fps and the action's key
range vs the BVH's Frame Time and Frames. Exits 1 if the max error exceeds --tol-mm or the fps / frame count is
wrong, 2 on a usage error.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

AXES = {   # name -> (axis_forward, axis_up, (3, 3) Blender world -> BVH frame)
    "none": ("Y", "Z", np.eye(3)),
    "default": ("-Z", "Y", np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])),
}


def read_joints_csv(path: Path):
    """joints3d.csv -> (frames (F,), names, joints (F, J, 3) camera m, flagged (F,) bool)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: no rows")
    names = [c[:-2] for c in rows[0] if c.endswith("_x") and c[:-2] + "_z" in rows[0]]
    frames = np.array([int(r["frame"]) for r in rows])
    joints = np.array([[[float(r[f"{n}_{a}"]) for a in "xyz"] for n in names] for r in rows])
    flagged = np.array([bool(int(float(r.get("flagged") or 0))) for r in rows])
    return frames, names, joints, flagged


def read_bvh_header(path: Path):
    """skeleton.bvh -> (joint names in file order, frames, frame time), from the text alone."""
    text = path.read_text()
    names = re.findall(r"^\s*(?:ROOT|JOINT)\s+(\S+)", text, flags=re.M)
    frames = int(re.search(r"Frames:\s*(\d+)", text).group(1))
    frame_time = float(re.search(r"Frame Time:\s*([0-9.eE+-]+)", text).group(1))
    return names, frames, frame_time


def blender_heads(bvh: Path, axes: str, names: list[str], n_frames: int):
    """Import bvh into an empty scene -> (heads (F, J, 3) in the BVH frame, info dict)."""
    import bpy
    fwd, up, to_bvh = AXES[axes]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not hasattr(bpy.ops.import_anim, "bvh"):
        import addon_utils
        addon_utils.enable("io_anim_bvh", default_set=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 24, 1.0        # Blender's default, so a change is visible
    scene.frame_start, scene.frame_end = 1, 1                # update_scene_duration only ever extends
    res = bpy.ops.import_anim.bvh(filepath=str(bvh), target="ARMATURE", global_scale=1.0, frame_start=1,
                                  use_fps_scale=False, update_scene_fps=True, update_scene_duration=True,
                                  use_cyclic=False, rotate_mode="NATIVE", axis_forward=fwd, axis_up=up)
    if "FINISHED" not in res:
        raise SystemExit(f"Blender's BVH import failed: {res}")
    arms = [o for o in scene.objects if o.type == "ARMATURE"]
    if len(arms) != 1:
        raise SystemExit(f"expected one armature after the import, found {len(arms)}")
    arm = arms[0]
    missing = [n for n in names if n not in arm.pose.bones]
    if missing:
        raise SystemExit(f"joints without a bone in Blender: {missing}")
    action = arm.animation_data.action if arm.animation_data else None
    info = {"fps": scene.render.fps / scene.render.fps_base, "fps_int": scene.render.fps,
            "fps_base": scene.render.fps_base, "frame_start": scene.frame_start, "frame_end": scene.frame_end,
            "action_range": tuple(action.frame_range) if action else None, "bones": len(arm.pose.bones),
            "matrix_world": [list(r) for r in arm.matrix_world]}
    heads = np.zeros((n_frames, len(names), 3))
    mw = arm.matrix_world
    for k in range(n_frames):
        scene.frame_set(scene.frame_start + k)
        for j, n in enumerate(names):
            heads[k, j] = tuple(mw @ arm.pose.bones[n].head)
    return heads @ to_bvh.T, info


def compare(label, heads_bvh, cam_to_world, frames, names, joints_cam, flagged, tol_mm, n_worst=5):
    R, t = cam_to_world[:3, :3], cam_to_world[:3, 3]
    heads_cam = (heads_bvh - t) @ R          # world = R cam + t  ->  cam = R^T (world - t)
    err = np.linalg.norm(heads_cam - joints_cam, axis=-1) * 1000.0      # (F, J) mm
    use = ~flagged
    e = err[use]
    print(f"\n[{label}] {int(use.sum())}/{len(frames)} frames compared ({int(flagged.sum())} flagged frames "
          f"skipped: the BVH repeats the previous pose there), {len(names)} joints")
    print("  frame   max mm    mean mm   worst joint")
    for k in np.flatnonzero(use):
        j = int(np.argmax(err[k]))
        print(f"  {frames[k]:5d}  {err[k].max():8.4f}  {err[k].mean():8.4f}   {names[j]}")
    per_joint = e.max(0)
    order = np.argsort(-per_joint)[:n_worst]
    print("  worst joints (max over frames, mm): "
          + ", ".join(f"{names[j]} {per_joint[j]:.4f}" for j in order))
    mx, mean = float(e.max()), float(e.mean())
    ok = mx <= tol_mm
    print(f"  OVERALL [{label}]: max {mx:.4f} mm, mean {mean:.4f} mm -> {'OK' if ok else 'FAIL'} "
          f"(tolerance {tol_mm} mm)")
    return ok, mx, mean


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("pred", type=Path, help="a `rgbddog predict` folder with skeleton.bvh, joints3d.csv, frame.json")
    ap.add_argument("--fps", type=float, default=None,
                    help="the recording's fps (default: --recording's intrinsics.json, else 1 / Frame Time)")
    ap.add_argument("--recording", type=Path, default=None, help="the recording folder (its intrinsics.json 'fps')")
    ap.add_argument("--tol-mm", type=float, default=1.0)
    ap.add_argument("--axes", choices=["both", *AXES], default="both")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    a = ap.parse_args(argv)
    bvh, jcsv, fjson = a.pred / "skeleton.bvh", a.pred / "joints3d.csv", a.pred / "frame.json"
    for p in (bvh, jcsv, fjson):
        if not p.is_file():
            print(f"missing {p}", file=sys.stderr)
            return 2
    import bpy
    print(f"bpy {bpy.app.version_string}, Python {sys.version.split()[0]}")
    frames, names, joints_cam, flagged = read_joints_csv(jcsv)
    bvh_names, bvh_frames, frame_time = read_bvh_header(bvh)
    frame = json.loads(fjson.read_text())
    T = np.array(frame["cam_to_world"], dtype=float)
    print(f"{bvh}: {len(bvh_names)} joints, {bvh_frames} frames, Frame Time {frame_time} s "
          f"({1 / frame_time:g} fps); frame '{frame['frame']}'")
    if sorted(bvh_names) != sorted(names):
        print(f"joint names differ: only in BVH {sorted(set(bvh_names) - set(names))}, "
              f"only in csv {sorted(set(names) - set(bvh_names))}", file=sys.stderr)
        return 1
    if bvh_frames != len(frames):
        print(f"BVH has {bvh_frames} frames, joints3d.csv {len(frames)}", file=sys.stderr)
        return 1
    fps = a.fps
    if fps is None and a.recording is not None:
        fps = float(json.loads((a.recording / "intrinsics.json").read_text())["fps"])
    if fps is None:
        fps = 1.0 / frame_time
    all_ok, results = True, {"bpy": bpy.app.version_string, "bvh": str(bvh), "frames": bvh_frames,
                             "frame_time": frame_time, "expected_fps": fps, "axes": {}}
    for axes in (AXES if a.axes == "both" else [a.axes]):
        heads, info = blender_heads(bvh, axes, names, bvh_frames)
        ok, mx, mean = compare(f"axes {axes}: forward {AXES[axes][0]}, up {AXES[axes][1]}", heads, T, frames,
                               names, joints_cam, flagged, a.tol_mm)
        keys = info["action_range"]
        n_keys = None if keys is None else int(round(keys[1] - keys[0] + 1))
        # the scene's range is not checked: the importer sets frame_end = frame_start + Frames, one frame past
        # the last key (io_anim_bvh _update_scene_duration), and never shortens a scene
        fps_ok = math.isclose(info["fps"], fps, rel_tol=1e-6) and n_keys == bvh_frames
        print(f"  Blender: scene fps {info['fps']:g} (render.fps {info['fps_int']}, fps_base {info['fps_base']:g}), "
              f"action keys {keys} ({n_keys} frames), scene range {info['frame_start']}..{info['frame_end']}, "
              f"{info['bones']} bones; expected {fps:g} fps, {bvh_frames} frames -> {'OK' if fps_ok else 'FAIL'}")
        all_ok &= ok and fps_ok
        results["axes"][axes] = {"max_mm": mx, "mean_mm": mean, "ok": ok, "fps_ok": fps_ok, **info}
    if a.json:
        a.json.write_text(json.dumps(results, indent=1) + "\n")
    print("\nRESULT:", "OK" if all_ok else "FAIL")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
