"""Cost growth of `rgbddog predict` (issue 18): wall time per stage and peak memory against the
recording's length and the image size. No stage may grow faster than linearly with the frame count.

    .venv/bin/python benchmarks/bench_cost.py --recording out/demo/recording --frames 100 1000 \\
        --sizes 512x424 1024x1024 --profile fast [--no-masks]

Recordings of each length are built by repeating a recording's frames (symbolic links; for another
image size the frames are first resized once, nearest neighbour, with the intrinsics scaled: the same
scene seen by a sensor with more pixels). Each run is one child process (its peak RSS is its own):
`rgbddog.predict` with the profile, then `Prediction.save` (meshes and overlays off, as a long
recording would be run). Stage times come from predict's progress callback: "network" is reading,
finding the dog and the network, "fitting" the refinement, "write" the files. --no-masks drops the
recording's mask/ so the dog is found from the depth (the profile's segmentation).
Prints one row per run, and the time per frame, which should stay flat as the length grows.
"""
import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_memory import tiled  # noqa: E402  (the same symlinked recording)

CHILD = r"""
import json, sys, time
import rgbddog
rec, out, profile = sys.argv[1:4]
marks = []
t0 = time.perf_counter()
pred = rgbddog.predict(rec, profile=profile, progress=lambda stage, done, total: marks.append((stage, time.perf_counter())))
t1 = time.perf_counter()
pred.save(out, meshes=False, overlays=False)
t2 = time.perf_counter()
last = {}                                   # each stage's last report, in the order the stages ran
for stage, t in marks:
    last[stage.split(" ")[0]] = t
stages, start = {}, t0
for name, t in last.items():                # a stage runs from the previous stage's last report to its own
    stages[name], start = t - start, t
stages["write"] = t2 - t1
print(json.dumps({"frames": len(pred.frames), "skipped": len(pred.skipped), "predict_s": t1 - t0,
                  "total_s": t2 - t0, "stages": stages}))
"""


def resized(src: Path, width: int, height: int, out: Path, masks: bool) -> Path:
    """The recording's frames at another size (nearest neighbour), intrinsics scaled to match."""
    cam = json.loads((src / "intrinsics.json").read_text())
    sx, sy = width / cam["width"], height / cam["height"]
    rows = np.minimum(((np.arange(height) + 0.5) / sy).astype(int), cam["height"] - 1)
    cols = np.minimum(((np.arange(width) + 0.5) / sx).astype(int), cam["width"] - 1)
    (out / "depth").mkdir(parents=True)
    if masks:
        (out / "mask").mkdir()
    for f in sorted((src / "depth").glob("*.png")):
        depth = np.asarray(Image.open(f))
        Image.fromarray(np.ascontiguousarray(depth[rows][:, cols]).astype(np.uint16)).save(out / "depth" / f.name)
        if masks:
            mask = np.asarray(Image.open(src / "mask" / f.name))
            Image.fromarray(np.ascontiguousarray(mask[rows][:, cols])).save(out / "mask" / f.name)
    cam |= {"width": width, "height": height, "fx": cam["fx"] * sx, "fy": cam["fy"] * sy,
            "cx": (cam["cx"] + 0.5) * sx - 0.5, "cy": (cam["cy"] + 0.5) * sy - 0.5}
    (out / "intrinsics.json").write_text(json.dumps(cam, indent=1))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--recording", required=True, help="a recording with depth/, mask/, intrinsics.json")
    ap.add_argument("--frames", type=int, nargs="+", default=[100, 1000])
    ap.add_argument("--sizes", nargs="+", default=["512x424"], help="WIDTHxHEIGHT of the frames")
    ap.add_argument("--profile", nargs="+", default=["fast"])
    ap.add_argument("--no-masks", action="store_true", help="find the dog from the depth (no mask/)")
    args = ap.parse_args()
    print(f"{'profile':9s} {'size':>9s} {'frames':>6s} {'masks':>6s} {'total s':>8s} {'ms/frame':>8s} "
          f"{'frames/s':>8s} {'peak MB':>8s}  stages (s)", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for size in args.sizes:
            w, h = (int(v) for v in size.lower().split("x"))
            src = resized(Path(args.recording), w, h, tmp / f"src_{size}", masks=not args.no_masks)
            for profile in args.profile:
                for n in args.frames:
                    run_dir = Path(tempfile.mkdtemp(dir=tmp))        # a profile may be listed twice
                    rec = tiled(src, n, run_dir / "rec")
                    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
                    t0 = time.perf_counter()
                    run = subprocess.run([sys.executable, "-c", CHILD, str(rec), str(run_dir / "out"),
                                          profile], check=True, capture_output=True, text=True)
                    wall = time.perf_counter() - t0
                    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
                    r = json.loads(run.stdout.strip().splitlines()[-1])
                    peak_txt = f"{peak / 1024:8.0f}" if peak > before else "   (<)  "
                    stages = ", ".join(f"{k} {v:.1f}" for k, v in r["stages"].items())
                    print(f"{profile:9s} {size:>9s} {n:6d} {'auto' if args.no_masks else 'given':>6s} {wall:8.1f} "
                          f"{1000 * wall / n:8.1f} {n / wall:8.1f} {peak_txt}  {stages} (process incl. start-up)",
                          flush=True)


if __name__ == "__main__":
    main()
