"""`rgbddog dataset show`: one training sample drawn as the network sees it."""
from __future__ import annotations

import io

import numpy as np

from ..body.skeleton import NUM_JOINTS, PARENTS
from ..data.targets import heatmaps


def sample_png(sample: dict) -> bytes:
    """A sample (`data.dataset.load_sample`) -> PNG bytes: the input crop with its joints (J3D256 pixels)
    and the xy heatmaps (max over joints)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    j = sample["j256"]
    fig, ax = plt.subplots(1, 2, figsize=(9, 4.5))
    d = sample["depth"].astype(float)
    ax[0].imshow(np.where(d > 0, d, np.nan), cmap="viridis")
    for c, p in enumerate(PARENTS):
        if p >= 0:
            ax[0].plot(j[[p, c], 0], j[[p, c], 1], color="r", lw=0.8)
    ax[0].set_title(f"{sample['dog']} {sample['action']}{' (mirrored)' if sample['mirrored'] else ''}, "
                    f"frame {sample['frame']}")
    size = sample["depth"].shape[0]
    maps = heatmaps(j, size, size // 4).reshape(NUM_JOINTS, 3, size // 4, size // 4)
    ax[1].imshow(maps[:, 0].max(0), cmap="magma")
    ax[1].set_title("xy heatmaps (max over joints)")
    for a in ax:
        a.set_axis_off()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    return buf.getvalue()
