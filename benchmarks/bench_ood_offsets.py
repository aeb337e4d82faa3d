"""How much of the out-of-distribution error is one constant offset per joint: read bench_ood.py's cached
sequences and split each sequence's PA-MPJPE into the mean residual of each joint (after the per-frame
Procrustes alignment: the same in every frame, e.g. where the artist's rig puts a shoulder inside the body
against where our skeleton has it, or a bias of the network for that body) and what is left (the part
that moves: how well the motion is followed).

    python benchmarks/bench_ood_offsets.py --out out/bench_ood [--views side] [--families walking running]

Per sequence (and the mean per model and refinement): PA-MPJPE in mm; "less offset" = the mean distance of
the residuals from each joint's mean residual (mm); the same two for bench_ood's static baseline (the
sequence's mean predicted pose on every frame); and moving ratio = less offset / the static's less offset
(the static pose's residuals less their own mean are the motion it misses). bench_ood's "PA / static" is
the same ratio without the offsets taken out: when most of both errors is the constant offset, that ratio
stays near 1 however well the motion is followed.

Units: millimetres (bench_ood's head units are per-frame scales; here the truth's own metres). Shared
joints only, as bench_ood scores them (the rows' `shared` joints: those with a true position).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_ood import add_cache_args, cached_sequences, static_pose  # noqa: E402

from rgbddog.eval.metrics import procrustes_align  # noqa: E402


def offset_split(pred: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    """(F, J, 3) predicted and true joints (m) -> (PA-MPJPE, PA-MPJPE less each joint's mean residual), mm."""
    residual = procrustes_align(pred, gt) - gt
    full = np.linalg.norm(residual, axis=-1).mean()
    less = np.linalg.norm(residual - residual.mean(0), axis=-1).mean()
    return 1000 * float(full), 1000 * float(less)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_cache_args(ap)
    args = ap.parse_args()
    summary: dict = {}
    print("| model | refine | sequence | PA-MPJPE mm | less offset mm | static mm | static less offset mm | moving ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for unit, rows, arrays in cached_sequences(args.out, args.views, args.families):
        gt = arrays["gt"]
        shared = np.isfinite(gt).all((0, 2))
        for row in rows:
            pred = arrays[f"pred_{row['refine']}"]
            ok = np.isfinite(pred[:, shared]).all((1, 2))
            p, g = pred[ok][:, shared], gt[ok][:, shared]
            full, less = offset_split(p, g)
            s_full, s_less = offset_split(static_pose(p), g)
            print(f"| {row['model']} | {row['refine']} | {unit} | {full:.1f} | {less:.1f} | {s_full:.1f} | "
                  f"{s_less:.1f} | {less / s_less:.2f} |")
            summary.setdefault((row["model"], row["refine"]), []).append((full, less, s_full, s_less))
    print("\n| model | refine | sequences | PA-MPJPE mm | less offset mm | PA / static | moving ratio |")
    print("|---|---|---|---|---|---|---|")
    for (model, refine), vals in summary.items():
        full, less, s_full, s_less = np.mean(vals, 0)
        print(f"| {model} | {refine} | {len(vals)} | {full:.1f} | {less:.1f} | {full / s_full:.2f} | {less / s_less:.2f} |")


if __name__ == "__main__":
    main()
