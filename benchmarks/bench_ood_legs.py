"""Is a leg put on its pair: read bench_ood.py's cached sequences and count, per sequence, the frames where
the true paws of a pair (the two hind paws, the two front paws) are far apart along the body and the
predicted ones are not.

    python benchmarks/bench_ood_legs.py --out out/bench_ood [--views side] [--families walking running]

A paw's place along the body is its swing (`eval.metrics.paw_swing`: its offset from the top of its own leg
along the TRUE skeleton's forward axis of the frame, used for the prediction too), metres. A pair is
"apart" in a frame when the true swings differ by more than --apart (15 cm), and "put together" when the
predicted swings of that frame differ by less than --together (5 cm): the network drew one leg where the
other is (on the held-out fox from the side, a far hind leg reaching forward under the belly put on the
near one, docs/network.md "Legs that move on their own"). Printed per sequence and model: frames, apart,
put together, for the hind and the front pair, and the mean paw-swing correlation of the pair's two legs.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_ood import add_cache_args, cached_sequences  # noqa: E402

from rgbddog.eval.metrics import body_forward, paw_swing, paw_swing_correlation  # noqa: E402

#: (name, left and right columns of paw_swing / SWING_LEGS)
PAIRS = (("hind", 2, 3), ("front", 0, 1))


def pair_counts(pred: np.ndarray, gt: np.ndarray, apart: float, together: float) -> dict:
    """(F, 43, 3) predicted and true joints (m, one frame for both) -> per pair (frames apart, of them put
    together, the mean paw r of its two legs)."""
    forward = body_forward(gt)
    g, p = paw_swing(gt, forward), paw_swing(pred, forward)
    r = paw_swing_correlation(pred, gt)
    out = {}
    for name, left, right in PAIRS:
        is_apart = np.abs(g[:, left] - g[:, right]) > apart
        put_together = is_apart & (np.abs(p[:, left] - p[:, right]) < together)
        out[name] = (int(is_apart.sum()), int(put_together.sum()), float(np.nanmean(r[[left, right]])))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_cache_args(ap)
    ap.add_argument("--apart", type=float, default=0.15, help="true swings this far apart (m)")
    ap.add_argument("--together", type=float, default=0.05, help="predicted swings this close (m)")
    args = ap.parse_args()
    totals: dict = {}
    print("| model | refine | sequence | frames | hind apart / put together | hind paw r | front apart / put together | front paw r |")
    print("|---|---|---|---|---|---|---|---|")
    for unit, rows, arrays in cached_sequences(args.out, args.views, args.families):
        gt = arrays["gt"]
        for row in rows:
            pred = arrays[f"pred_{row['refine']}"]
            ok = np.isfinite(pred).all((1, 2))           # (the truth is NaN where the rig has no such joint)
            c = pair_counts(pred[ok], gt[ok], args.apart, args.together)
            print(f"| {row['model']} | {row['refine']} | {unit} | {int(ok.sum())} | {c['hind'][0]} / {c['hind'][1]} "
                  f"| {c['hind'][2]:.2f} | {c['front'][0]} / {c['front'][1]} | {c['front'][2]:.2f} |")
            t = totals.setdefault((row["model"], row["refine"]), np.zeros(4, int))
            t += [c["hind"][0], c["hind"][1], c["front"][0], c["front"][1]]
    print("\n| model | refine | hind apart / put together | front apart / put together |")
    print("|---|---|---|---|")
    for (model, refine), t in totals.items():
        print(f"| {model} | {refine} | {t[0]} / {t[1]} | {t[2]} / {t[3]} |")


if __name__ == "__main__":
    main()
