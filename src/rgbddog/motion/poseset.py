"""Pose-set tools of the paper's Sec. 3.4: mirroring and near-duplicate removal (the features
the prior learns from are `prior.features`).

Rotations are local unit quaternions (w, x, y, z) of our 43-joint skeleton.
"""
from __future__ import annotations

import numpy as np

from ..body.skeleton import MIRROR
from ..body.motion import Motion


def mirror_quats(quats: np.ndarray) -> np.ndarray:
    """(..., 43, 4) -> the mirror image across the sagittal plane (x -> -x), left and right swapped.

    Reflecting a rotation R by M = diag(-1, 1, 1) gives M R M, whose quaternion is (w, x, -y, -z).
    """
    q = np.asarray(quats)[..., MIRROR, :].copy()
    q[..., 2:] *= -1.0
    return q


def mirror_motion(motion: Motion) -> Motion:
    """Mirror a motion of a left/right symmetric dog (our generated dogs are)."""
    flip = np.array([-1.0, 1.0, 1.0])
    return Motion(motion.offsets[MIRROR] * flip, mirror_quats(motion.quats), motion.root_pos * flip,
                  motion.translations[:, MIRROR] * flip, motion.frame_time)


def pose_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sum over joints of (1 - |q_a . q_b|): 0 for equal poses. a (..., J, 4), b (..., J, 4)."""
    return (1.0 - np.abs((a * b).sum(-1))).sum(-1)


def remove_near_duplicates(quats: np.ndarray, threshold: float = 0.1) -> np.ndarray:
    """Indices of the frames kept by the paper's rule (Sec. 3.4).

    The paper sums the quaternion dot products over bones and adds a
    candidate when its similarity to every kept pose passes a threshold of
    0.1. Read as a distance, sum(1 - |dot|), a candidate is kept when it is
    more than `threshold` from every pose already kept (greedy, in frame order).
    """
    quats = np.asarray(quats, dtype=np.float64)
    kept = [0]
    kept_q = [quats[0]]
    for f in range(1, len(quats)):
        if pose_distance(np.asarray(kept_q), quats[f][None]).min() > threshold:
            kept.append(f)
            kept_q.append(quats[f])
    return np.asarray(kept)
