"""docs/noise.png: clean, Kinect-v2-noisy and structured-light depth of the same frames (cf. the paper's Fig. 5).

    .venv/bin/python scripts/make_noise_figure.py
"""
import io

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rgbddog.body.dog import make_dog  # noqa: E402
from rgbddog.body.kinematics import forward_kinematics, linear_blend_skinning  # noqa: E402
from rgbddog.body.params import preset  # noqa: E402
from rgbddog.files import atomic_write  # noqa: E402
from rgbddog.motion.generate import ActionSpec, generate  # noqa: E402
from rgbddog.camera import KINECT_V2 as cam, orbit_pose  # noqa: E402
from rgbddog.render.noise import apply_kinect_v2  # noqa: E402
from rgbddog.render.scene import render_depth  # noqa: E402

dog = make_dog(preset("border_collie"))
motion, _ = generate(dog, ActionSpec("trot", seconds=1.0))
_, T = forward_kinematics(motion.offsets, motion.quats, motion.root_pos, motion.translations)
fig, axes = plt.subplots(3, 4, figsize=(16, 9.3))
for col, (k, az) in enumerate(((10, 90), (25, 45), (40, 150), (55, 0))):
    verts = linear_blend_skinning(dog.vertices_common, dog.weights, T[k:k + 1], dog.rest_joints)[0]
    R, t = orbit_pose(verts.mean(0) * [1, 0, 1] + [0, 0.3, 0], 0.0, az, 20.0, 2.2)
    clean, mask = render_depth(verts, dog.faces, cam, R, t)
    noisy = apply_kinect_v2(clean, cam.fx, cam.fy, cam.cx, cam.cy, np.random.default_rng(k))
    sl, _ = render_depth(verts, dog.faces, cam, R, t, structured_light=True)
    ys, xs = np.nonzero(mask)
    crop = (slice(max(ys.min() - 30, 0), ys.max() + 30), slice(max(xs.min() - 30, 0), xs.max() + 30))
    for row, img in enumerate((clean, noisy, sl)):
        shown = np.where(img > 0, img, np.nan)[crop]
        axes[row, col].imshow(shown, cmap="viridis", vmin=np.nanmin(shown), vmax=np.nanpercentile(shown, 98))
        axes[row, col].set_axis_off()
    axes[0, col].set_title(f"azimuth {az} deg", fontsize=9)
axes[0, 0].text(-0.08, 0.5, "clean", transform=axes[0, 0].transAxes, rotation=90, va="center")
axes[1, 0].text(-0.08, 0.5, "kinect_v2 noise", transform=axes[1, 0].transAxes, rotation=90, va="center")
axes[2, 0].text(-0.08, 0.5, "structured light", transform=axes[2, 0].transAxes, rotation=90, va="center")
fig.suptitle("Synthetic depth of a trotting border collie: clean, Kinect v2 noise model, structured-light model")
fig.tight_layout()
buf = io.BytesIO()
fig.savefig(buf, format="png", dpi=70)
atomic_write("docs/noise.png", lambda f: f.write(buf.getvalue()))
print("wrote docs/noise.png")
