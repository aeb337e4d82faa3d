"""Peak memory of `rgbddog predict` against the recording's length (issue 16: memory must not grow per frame).

    .venv/bin/python benchmarks/bench_memory.py --recording out/demo/recording --frames 80 320 [--refine none]

Builds recordings of the given lengths by repeating a recording's frames (depth, mask, intrinsics.json;
symbolic links, so nothing is copied), runs `rgbddog predict` on each in a child process (meshes and
overlays off, so the figure is the pipeline's, not the writers') and prints its peak RSS (ru_maxrss of
the child) and wall time. A flat peak means a long recording streams. With --sample-s S, the child's
resident memory every S seconds, beside its last progress line where it wrote one.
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


def _rss_mb(pid: int) -> float:
    """A live process's resident memory (VmRSS), MB; 0 when it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def _last_stage(stderr: Path) -> str:
    """The last progress line predict wrote (its stage and count)."""
    text = stderr.read_text(errors="replace").replace("\r", "\n").strip().splitlines()
    return text[-1][:70] if text else ""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--recording", required=True, help="a recording with depth/, mask/, intrinsics.json")
    ap.add_argument("--frames", type=int, nargs="+", default=[80, 320])
    ap.add_argument("--refine", default="prior+mesh")
    ap.add_argument("--sample-s", type=float, default=0.0,
                    help="> 0: also print the child's RSS (/proc VmRSS) this often, with its last progress line")
    args = ap.parse_args()
    for n in args.frames:
        with tempfile.TemporaryDirectory() as tmp:
            rec = tiled(Path(args.recording), n, Path(tmp) / "rec")
            before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            t0 = time.perf_counter()
            with open(Path(tmp) / "stderr.txt", "w+") as err:       # kept for a failure's message
                child = subprocess.Popen([sys.executable, "-m", "rgbddog", "predict", str(rec), "--out",
                                          str(Path(tmp) / "pred"), "--refine", args.refine, "--no-meshes",
                                          "--no-overlays"], stdout=subprocess.DEVNULL, stderr=err)
                while child.poll() is None:
                    try:
                        child.wait(timeout=args.sample_s or None)
                    except subprocess.TimeoutExpired:
                        print(f"  {time.perf_counter() - t0:7.0f} s  RSS {_rss_mb(child.pid):6.0f} MB  "
                              f"{_last_stage(Path(tmp) / 'stderr.txt')}", flush=True)
                run = child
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
