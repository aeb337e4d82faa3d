"""docs/coat.png: a bare labrador, the same with a 2 cm coat, a husky with 5 cm (body.coat), side and
three-quarter views of the rendered depth, shaded by its gradient.

    .venv/bin/python scripts/plot_coat.py [--out docs/coat.png]
"""
import argparse

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rgbddog.body.coat import coated  # noqa: E402
from rgbddog.body.dog import make_dog  # noqa: E402
from rgbddog.body.params import load_params  # noqa: E402
from rgbddog.camera import SENSORS, orbit_pose  # noqa: E402
from rgbddog.render.scene import render_depth  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/coat.png")
    args = ap.parse_args()
    cam = SENSORS["kinect_v2"]
    fig, ax = plt.subplots(2, 3, figsize=(15, 8))
    for col, (breed, length) in enumerate([("labrador", 0.0), ("labrador", 0.02), ("husky", 0.05)]):
        dog = coated(make_dog(load_params(breed)), length, np.random.default_rng(1))
        verts = dog.neutral_vertices
        for row, azimuth in enumerate([90, 30]):
            R, t = orbit_pose(verts.mean(0), 0.0, azimuth, 15, 1.6)
            depth, mask = render_depth(verts, dog.faces, cam, R, t, floor=False)
            ys, xs = np.nonzero(mask)
            crop = np.where(mask, depth, np.nan)[ys.min() - 5:ys.max() + 5, xs.min() - 5:xs.max() + 5]
            gy, gx = np.gradient(np.nan_to_num(crop, nan=np.nanmax(crop)))
            ax[row, col].imshow(np.clip(-(gx + gy) * 50, -1, 1), cmap="gray")
            ax[row, col].set_title(f"{breed}, coat {length * 100:.0f} cm, azimuth {azimuth}")
            ax[row, col].axis("off")
    plt.tight_layout()
    plt.savefig(args.out, dpi=70)


if __name__ == "__main__":
    main()
