"""Animated GIFs of a skinned dog and its skeleton (matplotlib + Pillow, no OpenGL)."""
from __future__ import annotations

import io

import numpy as np

from ..body.dog import Dog
from ..body.kinematics import forward_kinematics, linear_blend_skinning
from ..body.skeleton import PARENTS
from ..body.motion import Motion
from ..render.scene import box_mesh
from .meshplot import draw_mesh, draw_skeleton, project


def motion_gif(dog: Dog, motion: Motion, max_frames: int = 60, azimuth: float = -60.0, elevation: float = 15.0,
               size_px: int = 360, fps: float | None = None, title: str = "", props=()) -> bytes:
    """GIF bytes: every k-th frame (at most `max_frames`), mesh shaded, skeleton on top,
    the camera following the dog (y up, the ground y = 0 near the bottom); a grey line marks the ground,
    props (boxes) are grey. The view spans 1.3 times the dog's neutral size, widened (one scale for the
    whole motion, a 5% margin) when the mesh or skeleton of some frame would otherwise be cut off."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    step = max(1, int(np.ceil(motion.num_frames / max_frames)))
    idx = np.arange(0, motion.num_frames, step)
    joints, transforms = forward_kinematics(motion.offsets, motion.quats[idx], motion.root_pos[idx], motion.translations[idx])
    verts = linear_blend_skinning(dog.vertices_common, dog.weights, transforms, dog.rest_joints)
    span = 1.3 * float(np.ptp(dog.neutral_vertices, axis=0).max())
    centres = [project(v.mean(0, keepdims=True) * [1, 0, 1], azimuth, elevation)[0] for v in verts]
    view = span
    if _fitting_span(verts, joints, centres, azimuth, elevation, margin=0.0) > span:  # something would be cut off
        view = _fitting_span(verts, joints, centres, azimuth, elevation)
    frames = []
    for k in range(len(idx)):
        fig = plt.figure(figsize=(size_px / 90, size_px / 90), dpi=90)
        ax = fig.add_axes([0, 0, 1, 1])
        centre = centres[k]
        # the ground: a square patch around the dog
        g = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1], [-1, 0, -1]]) * 0.6 * span + joints[k, 0] * [1, 0, 1]
        gp = project(g, azimuth, elevation)
        ax.plot(gp[:, 0], gp[:, 1], color="0.7", lw=0.8)
        for box in props:
            bv, bf = box_mesh(box.centre, box.size)
            draw_mesh(ax, bv, bf, azimuth, elevation, color=(0.6, 0.65, 0.7))
        draw_mesh(ax, verts[k], dog.faces, azimuth, elevation)
        draw_skeleton(ax, joints[k], PARENTS, azimuth, elevation, color=(0.6, 0.0, 0.0))
        ax.set_xlim(centre[0] - 0.5 * view, centre[0] + 0.5 * view)
        ax.set_ylim(centre[1] - 0.25 * view, centre[1] + 0.75 * view)
        ax.set_aspect("equal")
        ax.axis("off")
        if title:
            ax.text(0.02, 0.97, title, transform=ax.transAxes, va="top", fontsize=8)
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        plt.close(fig)
        frames.append(Image.open(io.BytesIO(buf.getvalue())).convert("P", palette=Image.ADAPTIVE))
    out = io.BytesIO()
    frame_ms = 1000.0 * step * motion.frame_time if fps is None else 1000.0 / fps
    frames[0].save(out, format="GIF", save_all=True, append_images=frames[1:], duration=int(round(frame_ms)), loop=0)
    return out.getvalue()


def _fitting_span(verts, joints, centres, azimuth: float, elevation: float, margin: float = 0.05) -> float:
    """The smallest view span (the x range; y from -0.25 to 0.75 of it round each frame's centre) that keeps
    every frame's mesh and joints `margin` (a fraction of the span) inside the image."""
    need = 0.0
    for v, j, c in zip(verts, joints, centres):
        p = project(np.concatenate([v, j]), azimuth, elevation) - c
        need = max(need, 2 * np.abs(p[:, 0]).max() / (1 - 2 * margin),
                   -p[:, 1].min() / (0.25 - margin), p[:, 1].max() / (0.75 - margin))
    return float(need)
