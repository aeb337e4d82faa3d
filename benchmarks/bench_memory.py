"""Peak memory of `rgbddog predict` against the recording's length (issue 16: memory must not grow per frame).

    .venv/bin/python benchmarks/bench_memory.py --recording out/demo/recording --frames 80 320 [--refine none]

Builds recordings of the given lengths by repeating a recording's frames (depth, mask, intrinsics.json;
symbolic links, so nothing is copied), runs `rgbddog predict` on each in a child process (meshes and
overlays off, so the figure is the pipeline's, not the writers') and prints its peak RSS (ru_maxrss of
the child) and wall time. A flat peak means a long recording streams.
"""
import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def tiled(src: Path, n: int, out: Path) -> Path:
    """n frames: src's frames repeated, as symbolic links (its mask/ too, where it has one)."""
    depth = sorted((src / "depth").glob("*.png"))
    masks = (src / "mask").is_dir()
    (out / "depth").mkdir(parents=True)
    if masks:
        (out / "mask").mkdir()
    shutil.copy(src / "intrinsics.json", out / "intrinsics.json")
    for k in range(n):
        f = depth[k % len(depth)]
        os.symlink(f.resolve(), out / "depth" / f"{k:06d}.png")
        if masks:
            os.symlink((src / "mask" / f.name).resolve(), out / "mask" / f"{k:06d}.png")
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--recording", required=True, help="a recording with depth/, mask/, intrinsics.json")
    ap.add_argument("--frames", type=int, nargs="+", default=[80, 320])
    ap.add_argument("--refine", default="prior+mesh")
    args = ap.parse_args()
    for n in args.frames:
        with tempfile.TemporaryDirectory() as tmp:
            rec = tiled(Path(args.recording), n, Path(tmp) / "rec")
            before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            t0 = time.perf_counter()
            with open(Path(tmp) / "stderr.txt", "w+") as err:       # kept for a failure's message
                run = subprocess.run([sys.executable, "-m", "rgbddog", "predict", str(rec), "--out", str(Path(tmp) / "pred"),
                                      "--refine", args.refine, "--no-meshes", "--no-overlays"],
                                     stdout=subprocess.DEVNULL, stderr=err)
                if run.returncode:
                    err.seek(0)
                    sys.exit(f"predict failed (exit {run.returncode}) at {n} frames: {err.read()[-2000:]}")
            wall = time.perf_counter() - t0
            peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            note = "" if peak > before else " (not above an earlier run's peak: run one length per call)"
            print(f"{n:6d} frames, --refine {args.refine}: peak RSS {peak / 1024:.0f} MB{note}, "
                  f"{wall:.1f} s ({n / wall:.1f} frames/s)", flush=True)


if __name__ == "__main__":
    main()
