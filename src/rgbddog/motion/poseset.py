"""Pose-set tools of the paper's Sec. 3.4: mirroring and near-duplicate removal (the features
the prior learns from are `prior.features`); and leg jitter, a training-data augmentation.

Rotations are local unit quaternions (w, x, y, z) of our 43-joint skeleton; world frame y up, metres.
"""
from __future__ import annotations

import numpy as np

from ..body.skeleton import JOINT_NAMES, LEG_CHAINS, MIRROR, rotation_limits, unsided
from ..body.motion import Motion
from ..body.rotations import matrix_to_quat, matrix_to_rotvec, quat_to_matrix, rotvec_to_matrix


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


#: the leg joints leg jitter moves and each one's peak change per body axis (x flexes; y, z abduct and
#: twist), as fractions of the amplitude: the hip, shoulder, elbow, stifle, carpus and hock
_JITTER_SHARE = {"Arm": (1.0, 0.3, 0.3), "Forearm": (1.0, 0, 0), "Wrist": (1.0, 0, 0),
                 "Leg": (1.0, 0.3, 0.3), "LowerLeg": (1.0, 0, 0), "Ankle": (1.0, 0, 0)}


def jitter_legs(motion: Motion, neutral_quats: np.ndarray, amplitude: float, rng: np.random.Generator) -> Motion:
    """The motion with its four legs each move by their own smooth random change (peak amplitude
    radians of flexion at each of the leg's hip / shoulder, elbow / stifle, carpus / hock, a third of it
    sideways at the hip and shoulder), kept within the joints' anatomical ranges (`rotation_limits`;
    a joint already beyond them is not pushed farther), the root raised where a leg reaches below the
    lowest paw of the frame before (the floor is y = 0). Why: mocap and generated gaits move the legs in
    a few fixed patterns, and a network trained on them alone learns where a leg should be from where the
    others are; with each leg free it has to read each leg from the depth (a far hind leg in an unusual
    place was put on the near one: docs/network.md). neutral_quats (43, 4): the dog's stance, so that a
    joint's rotation is neutral x exp(omega) as in `motion.ik`. Each leg's change is a sum of two
    sinusoids, 0.3-1.5 Hz, random phases, its size drawn from 0.3-1 x amplitude."""
    F = motion.num_frames
    t = np.arange(F) * motion.frame_time
    limits = rotation_limits()
    neutral = quat_to_matrix(np.asarray(neutral_quats, float))
    R = quat_to_matrix(motion.quats)
    omega = matrix_to_rotvec(np.swapaxes(neutral, -1, -2)[None] @ R)          # (F, 43, 3)
    new, moved_joints = omega.copy(), []
    for chain in (c for pair in LEG_CHAINS for c in pair):
        size = amplitude * rng.uniform(0.3, 1.0)
        for j in chain:
            share = _JITTER_SHARE.get(unsided(JOINT_NAMES[j]))
            if share is None:
                continue
            moved_joints.append(j)
            for axis in range(3):
                if share[axis] == 0:
                    continue
                freq, phase = rng.uniform(0.3, 1.5, 2), rng.uniform(0, 2 * np.pi, 2)
                wave = 0.5 * np.sin(2 * np.pi * freq[:, None] * t + phase[:, None]).sum(0)
                lo = np.minimum(limits[j, axis, 0], omega[:, j, axis])
                hi = np.maximum(limits[j, axis, 1], omega[:, j, axis])
                new[:, j, axis] = np.clip(omega[:, j, axis] + size * share[axis] * wave, lo, hi)
    quats = np.array(motion.quats, float)
    quats[:, moved_joints] = matrix_to_quat(neutral[moved_joints][None] @ rotvec_to_matrix(new[:, moved_joints]))
    paws = [c[-1] for pair in LEG_CHAINS for c in pair]
    before = motion.joints()[:, paws, 1].min(1)
    moved = Motion(motion.offsets, quats, motion.root_pos, motion.translations, motion.frame_time)
    lift = np.maximum(before - moved.joints()[:, paws, 1].min(1), 0.0)
    return Motion(motion.offsets, quats, motion.root_pos + lift[:, None] * [0.0, 1.0, 0.0], motion.translations,
                  motion.frame_time)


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
