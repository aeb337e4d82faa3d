"""Kinect v2 style depth noise, applied to a clean depth image (metres, 0 = no reading).

What the model does, each effect a separate, seeded step:

1. axial noise: Gaussian along the ray with sigma_z(z, theta) =
   (AXIAL_A + AXIAL_B * (z - 0.5)^2) * (1 + AXIAL_ANGLE * tan^2(theta)),
   z in metres, theta the angle between the ray and the surface normal;
2. lateral noise: at depth edges a pixel takes a random 4-neighbour's depth
   with probability LATERAL_P (ragged silhouettes);
3. mixed ("flying") pixels: at depth jumps over FLYING_JUMP, a pixel on the
   far side takes, with probability FLYING_P, a depth between the two;
4. dropouts: no reading where the surface is seen at a grazing angle
   (probability rising from 0 at DROP_ANGLE_START to 1 at DROP_ANGLE_END),
   outside the working range, and in a few random holes;
5. quantisation to whole millimetres (what the PNG stores).

Values are our choices, sized to the magnitudes reported for the Kinect v2
(time of flight: a few millimetres of axial noise at 1-4 m, growing with
distance and with the incidence angle; mixed pixels at silhouettes; missing
data at grazing angles and beyond ~4.5 m): Fankhauser et al., "Kinect v2 for
mobile robot navigation: evaluation and modeling", ICAR 2015; Sarbolandi et
al., "Kinect range sensing: structured-light versus time-of-flight Kinect",
CVIU 2015; and the quadratic distance law of Nguyen, Izadi and Lovell,
"Modeling Kinect sensor noise for improved 3D reconstruction", 3DIMPVT 2012.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class KinectV2Noise:
    axial_a: float = 0.0012          # m, at 0.5 m and facing the camera
    axial_b: float = 0.0008          # m per m^2 beyond 0.5 m
    axial_angle: float = 0.1         # growth with tan^2 of the incidence angle
    lateral_p: float = 0.3
    flying_jump: float = 0.05        # m
    flying_p: float = 0.5
    drop_angle_start: float = 70.0   # degrees
    drop_angle_end: float = 85.0
    range_min: float = 0.5           # m
    range_max: float = 4.5
    holes_per_image: float = 3.0
    hole_radius_px: float = 3.0

    def sigma(self, z, theta=0.0):
        """Axial standard deviation (m) at depth z (m) and incidence angle theta (rad)."""
        return (self.axial_a + self.axial_b * (np.asarray(z) - 0.5) ** 2) * (1 + self.axial_angle * np.tan(theta) ** 2)


def incidence_angle(depth: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Angle (rad) between each pixel's ray and the surface normal estimated from the depth's gradients."""
    H, W = depth.shape
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    X = np.stack([(u - cx) / fx * depth, (v - cy) / fy * depth, depth], -1)
    du = np.gradient(X, axis=1)
    dv = np.gradient(X, axis=0)
    n = np.cross(du, dv)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    ray = X / np.maximum(np.linalg.norm(X, axis=-1, keepdims=True), 1e-12)
    return np.arccos(np.clip(np.abs((n * ray).sum(-1)), 0.0, 1.0))


def apply_kinect_v2(depth: np.ndarray, fx: float, fy: float, cx: float, cy: float, rng: np.random.Generator,
                    model: KinectV2Noise = KinectV2Noise()) -> np.ndarray:
    """Noisy copy of a clean depth image (metres, 0 = no reading), quantised to mm."""
    d = depth.astype(np.float64).copy()
    valid = d > 0
    theta = np.where(valid, incidence_angle(np.where(valid, d, 1.0), fx, fy, cx, cy), 0.0)
    # edges: a jump to a 4-neighbour (or a missing neighbour)
    pad = np.pad(d, 1, mode="edge")
    neigh = np.stack([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]])
    jump = np.abs(neigh - d[None])
    edge = valid & (jump.max(0) > model.flying_jump)
    # flying pixels: on the far side of a jump, somewhere between the two surfaces
    nearer = np.where(neigh > 0, neigh, np.inf).min(0)
    far_side = edge & (nearer < d - model.flying_jump)
    fly = far_side & (rng.random(d.shape) < model.flying_p)
    mix = rng.random(d.shape)
    out = np.where(fly, mix * d + (1 - mix) * nearer, d)
    # lateral: ragged edges
    lat = edge & ~fly & (rng.random(d.shape) < model.lateral_p)
    pick = rng.integers(0, 4, size=d.shape)
    out = np.where(lat, np.take_along_axis(neigh, pick[None], 0)[0], out)
    # axial noise
    out = out + rng.standard_normal(d.shape) * model.sigma(out, np.minimum(theta, np.radians(80)))
    # dropouts: grazing angles, range, holes
    a0, a1 = np.radians(model.drop_angle_start), np.radians(model.drop_angle_end)
    p_drop = np.clip((theta - a0) / (a1 - a0), 0.0, 1.0)
    drop = rng.random(d.shape) < p_drop
    drop |= (out < model.range_min) | (out > model.range_max)
    H, W = d.shape
    yy, xx = np.mgrid[0:H, 0:W]
    for _ in range(rng.poisson(model.holes_per_image)):
        cy0, cx0 = rng.integers(0, H), rng.integers(0, W)
        r = rng.uniform(1.0, 2.0) * model.hole_radius_px
        drop |= (yy - cy0) ** 2 + (xx - cx0) ** 2 < r * r
    out = np.where(valid & ~drop, out, 0.0)
    return np.round(out * 1000.0) / 1000.0
