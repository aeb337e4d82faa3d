"""A picture of poses drawn from the pose prior's root latent space (a sanity check of the prior)."""
from __future__ import annotations

import io

import numpy as np
import torch

from ..body.dog import Dog
from ..prior.features import features_to_pose
from ..prior.pose_prior import PosePrior, PriorDecoder


def sample_poses(prior: PosePrior, dog: Dog, n: int = 12, seed: int = 0, spread: float = 0.5):
    """n root latents (training latents moved by `spread` x their std, so new points, not only the
    training set) decoded down the tree -> (latents (n, q), local rotations (n, 43, 4), translations (n, 43, 3))."""
    dec = PriorDecoder(prior)
    lat = dec.latents["root"].numpy()
    rng = np.random.default_rng(seed)
    x = lat[rng.choice(len(lat), n, replace=len(lat) < n)] + spread * lat.std(0) * rng.normal(size=(n, lat.shape[1]))
    with torch.no_grad():
        rows = dec.features(dec.leaves_from_root(torch.from_numpy(x.astype(np.float32)))).numpy().astype(np.float64)
    q, t = features_to_pose(rows, np.tile(dog.neutral_quats, (n, 1, 1)), np.zeros((n, 43, 3)))
    return x, q, t


def prior_samples_png(prior: PosePrior, dog: Dog, n: int = 12, per_row: int = 4, seed: int = 0) -> bytes:
    """Skinned meshes of `sample_poses`, seen from the dog's left, in a grid; PNG bytes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .meshplot import draw_mesh
    x, q, t = sample_poses(prior, dog, n, seed)
    verts = dog.pose(q, np.tile(dog.offsets[0], (n, 1)), t)
    rows = int(np.ceil(n / per_row))
    fig, axes = plt.subplots(rows, per_row, figsize=(3 * per_row, 2.4 * rows))
    for k, ax in enumerate(np.ravel(axes)):
        ax.set_axis_off()
        if k >= n:
            continue
        lo, hi = draw_mesh(ax, verts[k], dog.faces, azimuth=90.0, elevation=10.0)
        ax.set_xlim(lo[0] - 0.05, hi[0] + 0.05)
        ax.set_ylim(lo[1] - 0.05, hi[1] + 0.05)
        ax.set_aspect("equal")
        ax.set_title("root latent (" + ", ".join(f"{v:.2f}" for v in x[k]) + ")", fontsize=7)
    fig.suptitle(f"poses drawn from the prior's root latent space ({dog.name})", fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()
