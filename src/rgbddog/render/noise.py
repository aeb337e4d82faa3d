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
from numba import njit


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


@njit(cache=True)
def _seed(seed):
    np.random.seed(seed)


@njit(cache=True, fastmath=True)
def _noise_kernel(d, fx, fy, cx, cy, a0, ab, aang, lat_p, fly_jump, fly_p, drop0, drop1, rmin, rmax):
    """One pass per pixel: normal from the neighbours, edges, flying and lateral pixels,
    axial noise, grazing and range dropouts (numba's RNG, seeded by `_seed`)."""
    H, W = d.shape
    out = np.zeros((H, W))
    for y in range(H):
        for x in range(W):
            z = d[y, x]
            if z <= 0:
                continue
            # 4-neighbours (edge-clamped)
            zl = d[y, max(x - 1, 0)]
            zr = d[y, min(x + 1, W - 1)]
            zu = d[max(y - 1, 0), x]
            zd = d[min(y + 1, H - 1), x]
            nearer = 1e9
            jump = 0.0
            for zn in (zl, zr, zu, zd):
                jump = max(jump, abs(zn - z))
                if zn > 0 and zn < nearer:
                    nearer = zn
            edge = jump > fly_jump
            # incidence angle from central differences of the back-projected points (flat where a neighbour is missing)
            zl_ = zl if zl > 0 else z
            zr_ = zr if zr > 0 else z
            zu_ = zu if zu > 0 else z
            zd_ = zd if zd > 0 else z
            ux = ((x + 1 - cx) / fx * zr_ - (x - 1 - cx) / fx * zl_) * 0.5
            uy = ((y - cy) / fy) * (zr_ - zl_) * 0.5
            uz = (zr_ - zl_) * 0.5
            vx = ((x - cx) / fx) * (zd_ - zu_) * 0.5
            vy = ((y + 1 - cy) / fy * zd_ - (y - 1 - cy) / fy * zu_) * 0.5
            vz = (zd_ - zu_) * 0.5
            nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            px, py, pz = (x - cx) / fx * z, (y - cy) / fy * z, z    # camera.back_project, inlined for numba
            nn = np.sqrt(nx * nx + ny * ny + nz * nz) * np.sqrt(px * px + py * py + pz * pz)
            c = abs(nx * px + ny * py + nz * pz) / nn if nn > 0 else 1.0
            theta = np.arccos(min(c, 1.0))
            val = z
            if edge:
                if nearer < z - fly_jump and np.random.random() < fly_p:
                    m = np.random.random()
                    val = m * z + (1 - m) * nearer
                elif np.random.random() < lat_p:
                    k = np.random.randint(4)
                    val = (zl, zr, zu, zd)[k]
                    if val <= 0:
                        continue
            t2 = np.tan(min(theta, 1.396)) ** 2
            sigma = (a0 + ab * (val - 0.5) ** 2) * (1 + aang * t2)
            val += np.random.standard_normal() * sigma
            p_drop = min(max((theta - drop0) / (drop1 - drop0), 0.0), 1.0)
            if np.random.random() < p_drop or val < rmin or val > rmax:
                continue
            out[y, x] = val
    return out


def apply_kinect_v2(depth: np.ndarray, fx: float, fy: float, cx: float, cy: float, rng: np.random.Generator,
                    model: KinectV2Noise = KinectV2Noise()) -> np.ndarray:
    """Noisy copy of a clean depth image (metres, 0 = no reading), quantised to mm.
    Deterministic for a given `rng` state."""
    _seed(int(rng.integers(0, 2**31 - 1)))
    m = model
    out = _noise_kernel(np.ascontiguousarray(depth, dtype=np.float64), fx, fy, cx, cy, m.axial_a, m.axial_b,
                        m.axial_angle, m.lateral_p, m.flying_jump, m.flying_p, np.radians(m.drop_angle_start),
                        np.radians(m.drop_angle_end), m.range_min, m.range_max)
    H, W = depth.shape
    for _ in range(rng.poisson(m.holes_per_image)):          # random holes
        cy0, cx0 = rng.integers(0, H), rng.integers(0, W)
        r = rng.uniform(1.0, 2.0) * m.hole_radius_px
        y0, y1 = max(int(cy0 - r), 0), min(int(cy0 + r) + 1, H)
        x0, x1 = max(int(cx0 - r), 0), min(int(cx0 + r) + 1, W)
        yy, xx = np.mgrid[y0:y1, x0:x1]
        out[y0:y1, x0:x1][(yy - cy0) ** 2 + (xx - cx0) ** 2 < r * r] = 0.0
    return np.round(out * 1000.0) / 1000.0
