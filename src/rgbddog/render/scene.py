"""A frame's scene (dog, floor, props) rendered to depth and a dog mask.

World frame y up, metres. Labels: 1 dog, 2 floor, 3 props (poles, table).
The mask is the dog's own label, separate from the depth, which shows
everything the camera sees.
"""
from __future__ import annotations

import numpy as np

from ..camera import Intrinsics
from .raster import rasterize

DOG, FLOOR, PROP = 1, 2, 3


def box_mesh(centre, size) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box: 8 vertices, 12 triangles (outward normals)."""
    c, h = np.asarray(centre, float), 0.5 * np.asarray(size, float)
    v = c + h * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return v, np.array([t for a, b, c_, d in quads for t in ((a, b, c_), (a, c_, d))])


def floor_mesh(centre_xz, half_size: float = 6.0, cells: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A square of the ground plane y = 0 split into cells x cells quads (so no triangle is huge)."""
    xs = np.linspace(-half_size, half_size, cells + 1)
    gx, gz = np.meshgrid(xs + centre_xz[0], xs + centre_xz[1], indexing="ij")
    v = np.stack([gx.ravel(), np.zeros(gx.size), gz.ravel()], -1)
    idx = np.arange(v.shape[0]).reshape(cells + 1, cells + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return v, np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)])


def render_depth(dog_vertices: np.ndarray, dog_faces: np.ndarray, cam: Intrinsics, R: np.ndarray, t: np.ndarray,
                 props=(), floor: bool = True, structured_light: bool = False,
                 extra=()) -> tuple[np.ndarray, np.ndarray]:
    """World-frame dog mesh -> (depth (H, W) metres, 0 = no reading; dog mask (H, W) bool).
    structured_light: the depth as a structured-light sensor measures it (render.structured_light);
    the mask stays the exact silhouette. extra: more world-frame meshes [(vertices, faces)] seen in the
    depth as props (walls, furniture, people: render.clutter); the mask is the dog pixels they leave visible."""
    parts = [(dog_vertices, dog_faces, DOG)]
    if floor:
        parts.append((*floor_mesh(dog_vertices[:, [0, 2]].mean(0)), FLOOR))
    for box in props:
        parts.append((*box_mesh(box.centre, box.size), PROP))
    for v, f in extra:
        parts.append((np.asarray(v, float), np.asarray(f), PROP))
    verts, faces, labels, offset = [], [], [], 0
    for v, f, lab in parts:
        verts.append(v)
        faces.append(f + offset)
        labels.append(np.full(len(f), lab, dtype=np.uint8))
        offset += len(v)
    world = np.concatenate(verts)
    cam_pts = world @ R.T + t
    faces, labels = np.concatenate(faces), np.concatenate(labels)
    depth, label = rasterize(cam_pts, faces, labels, cam)
    if structured_light:
        from .structured_light import structured_light_depth
        depth = structured_light_depth(cam_pts, faces, labels, cam)
    return depth, label == DOG
