"""Dataset generation throughput: render + noise + crop + targets, samples per second.

    .venv/bin/python benchmarks/bench_dataset.py [--workers 2] [--config benchmarks/dataset_bench.json]

On a shared machine the wall-clock rate depends on the load; the CPU time per sample (all processes,
user + sys) does much less, so both are printed.
"""
import argparse
import resource
import shutil
import tempfile
import time
from pathlib import Path

import h5py

from rgbddog.data.dataset import DatasetConfig, generate_dataset


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", default=str(Path(__file__).with_name("dataset_bench.json")))
    args = ap.parse_args()
    cfg = DatasetConfig.from_file(args.config)
    out = Path(tempfile.mkdtemp())
    cpu = lambda: sum(getattr(resource.getrusage(w), f) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
                      for f in ("ru_utime", "ru_stime"))
    try:
        t, c = time.perf_counter(), cpu()
        generate_dataset(cfg, out, list(range(len(cfg.units()))), workers=args.workers)
        el, c = time.perf_counter() - t, cpu() - c
        n = sum(h5py.File(p)["frame"].shape[0] for p in out.glob("shard_*.h5"))
        size = sum(p.stat().st_size for p in out.glob("shard_*.h5"))
        peak = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
        print(f"{len(cfg.units())} shards, {n} samples kept in {el:.1f} s with {args.workers} workers: "
              f"{n / el:.1f} samples/s ({c / max(n, 1) * 1000:.0f} ms CPU per sample, {n / max(c, 1e-9):.1f} samples per "
              f"CPU-second: the load-independent figure); {size / max(n, 1) / 1024:.1f} KB per sample; peak RSS {peak / 1024:.0f} MB per process")
        print(f"paper scale (830k samples) at this rate: {830_000 / (n / el) / 3600:.1f} hours")
    finally:
        shutil.rmtree(out)


if __name__ == "__main__":
    main()
