"""Flat-shaded mesh pictures with matplotlib (no OpenGL): painter's algorithm.

Good enough to look at a few thousand triangles; the depth renderer of the
data stage is the fast, exact one.
"""
from __future__ import annotations

import numpy as np


def view_matrix(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Rotation taking body-frame points (x left, y up, z forward) to view axes
    (x right on screen, y up on screen, z towards the viewer).

    azimuth 90 looks at the dog's left side, 0 at its face.
    """
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    # viewer direction (from the dog towards the camera), in body axes
    toward = np.array([np.sin(a) * np.cos(e), np.sin(e), np.cos(a) * np.cos(e)])
    right = np.cross(np.array([0.0, 1.0, 0.0]), toward)
    right /= np.linalg.norm(right)
    up = np.cross(toward, right)
    return np.stack([right, up, toward])


def project(points, azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """(N, 3) body-frame points -> (N, 2) orthographic screen coordinates (metres)."""
    return (np.asarray(points) @ view_matrix(azimuth_deg, elevation_deg).T)[:, :2]


def draw_mesh(ax, vertices, faces, azimuth=90.0, elevation=10.0, color=(0.78, 0.62, 0.45),
              offset=(0.0, 0.0), edge=False):
    """Draw a mesh on a 2D matplotlib axis; returns the projected 2D bounds."""
    from matplotlib.collections import PolyCollection

    R = view_matrix(azimuth, elevation)
    v = np.asarray(vertices) @ R.T
    tri = v[faces]                                           # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    visible = n[:, 2] > 0
    light = np.array([0.3, 0.5, 0.8])
    light /= np.linalg.norm(light)
    shade = 0.35 + 0.65 * np.clip(n @ light, 0, 1)
    order = np.argsort(tri[:, :, 2].mean(1))
    order = order[visible[order]]
    colors = np.clip(np.asarray(color)[None] * shade[order, None], 0, 1)
    polys = tri[order, :, :2] + np.asarray(offset)
    ax.add_collection(PolyCollection(polys, facecolors=colors,
                                     edgecolors=(0, 0, 0, 0.15) if edge else colors, linewidths=0.2))
    return v[:, :2].min(0) + offset, v[:, :2].max(0) + offset


def draw_skeleton(ax, joints, parents, azimuth=90.0, elevation=10.0, offset=(0.0, 0.0), color="k"):
    """Bones as lines, joints as dots, in the same projection as `draw_mesh`."""
    R = view_matrix(azimuth, elevation)
    p = np.asarray(joints) @ R.T
    for j, par in enumerate(parents):
        if par >= 0:
            ax.plot([p[par, 0] + offset[0], p[j, 0] + offset[0]], [p[par, 1] + offset[1], p[j, 1] + offset[1]],
                    color=color, lw=0.8)
    ax.scatter(p[:, 0] + offset[0], p[:, 1] + offset[1], s=3, color=color, zorder=3)
