"""Latency and dropped frames of `rgbddog live` replaying a recording in real time (issue 18).

    .venv/bin/python benchmarks/bench_live.py --recording out/demo/recording --frames 300 --fps 30 [--threads 1 0]

Builds a recording of --frames frames by repeating the given one's (symbolic links, as bench_memory.py),
replays it at --fps in real time (`io.live_sensors.replay`: a reader thread delivers frame k at
t0 + k / fps into a one-frame mailbox, the newest wins) through `pipeline.live`, and prints per mode the
latency arrival -> joints (p50 / p95 / max), the frames processed and dropped and the processed rate.
Modes: masks (the recording's masks given: network + checks only) and continuity (the dog segmented in
every frame, tracked); --refine fast (default, as rgbddog live) or none. The load average before and after is printed: on a shared machine the figures
move with it.
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_memory import tiled  # noqa: E402  (the same symlinked recording)


def run(rec: Path, fps: float, mode: str, net, device: str, seconds: float | None, threads: int | None,
        refine: str = "fast") -> dict:
    from rgbddog.io.live_sensors import replay
    from rgbddog.pipeline.live import latency_summary, live
    from rgbddog.refine.fast import FastRefiner
    stream = live(replay(rec, fps=fps, masks=mode == "masks"), model=net, segment="continuity", device=device,
                  threads=threads, refiner=FastRefiner(fps=fps) if refine == "fast" else None)
    out, t0 = [], time.perf_counter()
    for j in stream:
        out.append(j)
        if seconds is not None and time.perf_counter() - t0 > seconds:
            break
    stream.close()
    return latency_summary(out, stream.dropped)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--recording", required=True, help="a recording with depth/, mask/, intrinsics.json")
    ap.add_argument("--frames", type=int, default=300, help="length of the tiled recording")
    ap.add_argument("--fps", type=float, default=30.0, help="replay rate (the demo recording's own is 10)")
    ap.add_argument("--modes", nargs="+", default=["masks", "continuity"], choices=["masks", "continuity"])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--refine", default="fast", choices=["fast", "none"], help="rgbddog live --refine")
    ap.add_argument("--seconds", type=float, default=None, help="stop each mode after this long")
    ap.add_argument("--threads", type=int, nargs="+", default=[1], help="torch intra-op threads to compare, "
                    "in turn (0: torch's default on this machine)")
    args = ap.parse_args()
    from rgbddog.net.model import load_model
    from rgbddog.shipped import network_path
    net = load_model(network_path())
    import torch
    own = torch.get_num_threads()                       # "0": torch's default here, restored each run
    with tempfile.TemporaryDirectory() as tmp:
        rec = tiled(Path(args.recording), args.frames, Path(tmp) / "rec")
        for mode in args.modes:
            for threads in args.threads:
                load = os.getloadavg()[0]
                s = run(rec, args.fps, mode, net, args.device, args.seconds, threads or own, args.refine)
                print(f"{mode:10s} torch threads {threads or own}: {args.frames} frames at {args.fps:g} frames/s: "
                      f"processed {s['frames']} ({s['with_joints']} with joints), dropped {s['dropped']}; latency "
                      f"p50 {1000 * s['latency_p50_s']:.0f} ms, p95 {1000 * s['latency_p95_s']:.0f} ms, max "
                      f"{1000 * s['latency_max_s']:.0f} ms; {s['processed_fps']:.1f} frames/s processed "
                      f"(load {load:.1f} -> {os.getloadavg()[0]:.1f})", flush=True)

if __name__ == "__main__":
    main()
