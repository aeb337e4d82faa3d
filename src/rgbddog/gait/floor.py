"""The floor plane, fitted from the paws where they are slowest (standing on it): RANSAC, then least squares
(`segment.floor.ransac_plane`, `lsq_plane`: the same plane fits as the depth floor).

There is no floor in a prediction's files, so it comes from the joints: the camera-frame positions of
the four toe tips in the frames where each one moves least lie on the ground. Up (against gravity) is the
plane's normal, turned towards the trunk."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..segment.floor import lsq_plane, ransac_plane


@dataclass(frozen=True)
class Floor:
    point: np.ndarray       # (3,) a point on the floor, camera frame, m
    up: np.ndarray          # (3,) unit normal, pointing from the floor to the body
    inliers: int            # paw positions the plane was fitted to
    rms: float              # their distance to the plane, m (root mean square)

    def height(self, p: np.ndarray) -> np.ndarray:
        """(..., 3) points -> (...) height above the floor, m."""
        return (np.asarray(p) - self.point) @ self.up

    def flatten(self, p: np.ndarray) -> np.ndarray:
        """(..., 3) points -> their projections onto the floor (camera frame)."""
        return p - self.height(p)[..., None] * self.up


def fit_floor(paws: np.ndarray, speed: np.ndarray, trunk: np.ndarray, slow_fraction: float = 0.3,
              tol: float | None = None, iters: int = 300, seed: int = 0) -> Floor:
    """paws (F, P, 3) and their speeds (F, P); trunk (F, 3) a point on the trunk (for the normal's sign).

    Candidates: each paw in its slowest `slow_fraction` of frames. tol (m): inlier distance, default
    max(1.5 cm, 8% of the median trunk-to-paw distance)."""
    F, P = speed.shape
    cand = []
    for k in range(P):
        ok = np.isfinite(speed[:, k])
        if ok.sum() < 3:
            continue
        cut = np.quantile(speed[ok, k], slow_fraction)
        cand.append(paws[ok & (speed[:, k] <= cut), k])
    pts = np.concatenate(cand) if cand else np.zeros((0, 3))
    if len(pts) < 6:
        raise InputError("too few paw positions to fit the floor; the prediction needs more frames")
    if tol is None:
        tol = max(0.015, 0.08 * float(np.nanmedian(np.linalg.norm(paws - trunk[:, None], axis=-1))))
    plane = ransac_plane(pts, np.random.default_rng(seed), iters, tol)
    best = None if plane is None else plane[2]
    if best is None or best.sum() < 6:
        raise InputError("could not fit a floor plane to the paws; are all four legs in the prediction?")
    for _ in range(2):                       # least squares on the inliers, then once more on its inliers
        c, n = lsq_plane(pts[best])
        best = np.abs((pts - c) @ n) < tol
        best = best if best.sum() >= 6 else np.abs((pts - c) @ n) < 2 * tol
    c, n = lsq_plane(pts[best])
    if np.nanmedian((trunk - c) @ n) < 0:
        n = -n
    rms = float(np.sqrt(np.mean(((pts[best] - c) @ n) ** 2)))
    return Floor(c, n, int(best.sum()), rms)
