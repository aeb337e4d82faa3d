"""A picture of many dogs standing side by side, at one scale, on one ground line."""
from __future__ import annotations

import io

import numpy as np

from ..body.dog import Dog
from .meshplot import draw_mesh, project


def gallery_png(dogs: list[Dog], per_row: int = 10, azimuth: float = -90.0, elevation: float = 8.0) -> bytes:
    """PNG bytes: dogs sorted by withers height, shaded side views, same scale."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dogs = sorted(dogs, key=lambda d: d.params.withers_height if d.params else d.neutral_joints[:, 1].max())
    rows = [dogs[i:i + per_row] for i in range(0, len(dogs), per_row)]
    fig, axes = plt.subplots(len(rows), 1, figsize=(2.4 * per_row, 3.2 * len(rows)), squeeze=False)
    cmap = matplotlib.colormaps["tab20"]
    for r, (ax, row) in enumerate(zip(axes[:, 0], rows)):
        x = 0.0
        for k, dog in enumerate(row):
            v = dog.neutral_vertices
            # place the dog so its back end starts at x (side view from the right: forward = +screen x)
            p2 = project(v, azimuth, elevation)
            lo, hi = p2.min(0), p2.max(0)
            shift = x - lo[0]
            color = np.array(cmap((r * per_row + k) % 20)[:3]) * 0.5 + 0.45
            draw_mesh(ax, v, dog.faces, azimuth, elevation, offset=(shift, 0.0), color=color)
            height = dog.params.withers_height if dog.params is not None else float(v[:, 1].max())
            ax.text(shift + 0.5 * (lo[0] + hi[0]), -0.08, f"{dog.name.replace('_', ' ')}\n{height:.2f} m",
                    ha="center", va="top", fontsize=8)
            x = shift + hi[0] + 0.08
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_xlim(-0.05, max(x, 1.0))
        ax.set_ylim(-0.22, 1.15)
        ax.set_aspect("equal")
        ax.axis("off")
    fig.suptitle("rgbddog breed presets (neutral stance, same scale; withers height below)", fontsize=11)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()
