"""Mesh-to-point-cloud matching (supplementary "Exploiting Depth Information to Solve Shape", Algorithm 3).

The dog's depth pixels are back-projected to a point cloud with normals; the posed, skinned mesh is
matched to it by nearest neighbour in both directions, a match kept only when the two normals are
within 70 degrees (which also drops the mesh's far side, whose normals face away from the camera).
`rgbddog.refine.fit` adds the mean matched distance to Eq. 1 and re-matches while the fit improves
(Methods 2-5). Camera frame, OpenCV axes (x right, y down, z forward), metres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..camera import back_project


@dataclass(frozen=True)
class DepthCloud:
    """points (P, 3) and unit normals (P, 3) facing the camera, camera frame, metres."""
    points: np.ndarray
    normals: np.ndarray


def depth_cloud(depth_m: np.ndarray, mask: np.ndarray, cam, crop=None, max_points: int = 1500,
                seed: int = 0) -> DepthCloud:
    """Masked depth (H, W) metres -> DepthCloud. cam = (fx, fy, cx, cy) of the full image; crop = (a, bx, by)
    when the image is a network crop (full pixel = (crop pixel - b) / a). Normals from the neighbouring
    pixels' cross product; pixels whose neighbours are off the dog or jump > 5 cm get no point."""
    fx, fy, cx, cy = cam
    H, W = depth_m.shape
    j, i = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    u, v = (j, i) if crop is None else ((j - crop[1]) / crop[0], (i - crop[2]) / crop[0])
    z = np.where(mask & (depth_m > 0), depth_m, np.nan)
    P = back_project(u, v, z, fx, fy, cx, cy)
    dx = P[1:-1, 2:] - P[1:-1, :-2]
    dy = P[2:, 1:-1] - P[:-2, 1:-1]
    n = np.cross(dx, dy)
    ok = (np.isfinite(n).all(-1) & np.isfinite(P[1:-1, 1:-1]).all(-1)
          & (np.abs(dx[..., 2]) < 0.05) & (np.abs(dy[..., 2]) < 0.05))
    pts, nrm = P[1:-1, 1:-1][ok], n[ok]
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-12)
    nrm = np.where(((nrm * pts).sum(-1) > 0)[:, None], -nrm, nrm)        # face the camera
    if len(pts) > max_points:
        keep = np.random.default_rng(seed).choice(len(pts), max_points, replace=False)
        pts, nrm = pts[keep], nrm[keep]
    return DepthCloud(pts, nrm)


def make_matches(src: np.ndarray, src_n: np.ndarray, dst: np.ndarray, dst_n: np.ndarray,
                 max_angle_deg: float = 70.0) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 3: each source point's nearest target point, kept when their normals differ by less than
    max_angle_deg -> (source indices, target indices)."""
    _, nn = cKDTree(dst).query(src)
    ok = (src_n * dst_n[nn]).sum(-1) > np.cos(np.radians(max_angle_deg))
    return np.flatnonzero(ok), nn[ok]


def mesh_cloud_pairs(vertices: np.ndarray, normals: np.ndarray, cloud: DepthCloud, mutual: bool = False,
                     max_angle_deg: float = 70.0) -> tuple[np.ndarray, np.ndarray]:
    """Matches both ways (m1: mesh -> cloud, m2: cloud -> mesh) as (vertex indices, point indices);
    mutual: only the pairs found in both directions (Methods 4-5)."""
    v1, p1 = make_matches(vertices, normals, cloud.points, cloud.normals, max_angle_deg)
    p2, v2 = make_matches(cloud.points, cloud.normals, vertices, normals, max_angle_deg)
    if mutual:
        both = np.intersect1d(v1 * len(cloud.points) + p1, v2 * len(cloud.points) + p2)
        return both // len(cloud.points), both % len(cloud.points)
    return np.concatenate([v1, v2]), np.concatenate([p1, p2])
