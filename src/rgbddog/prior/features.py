"""The pose features the prior learns from, and back: ear-free local rotations of the 43-joint
skeleton (unit quaternions (w, x, y, z), sign fixed to w >= 0) and the shoulder translations.
"""
from __future__ import annotations

import numpy as np

from ..body.skeleton import EAR_JOINTS, JOINT_NAMES, ROTATION_AXES, TRANSLATING_JOINTS


#: joints whose rotations the pose prior models: every joint with a degree of
#: freedom except the root (fitted separately) and the ears (soft tissue).
PRIOR_JOINTS = tuple(j for j, n in enumerate(JOINT_NAMES)
                     if j != 0 and ROTATION_AXES[n] and j not in EAR_JOINTS)
PRIOR_TRANSLATIONS = tuple(j for j in TRANSLATING_JOINTS if j not in EAR_JOINTS)


def prior_features(quats: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """(F, 43, 4) rotations and (F, 43, 3) translations -> (F, D) rows for the pose prior:
    quaternions (sign fixed to w >= 0) of PRIOR_JOINTS and the shoulder translations; no ears."""
    q = np.asarray(quats)[:, list(PRIOR_JOINTS)]
    q = np.where(q[..., :1] < 0, -q, q)
    t = np.asarray(translations)[:, list(PRIOR_TRANSLATIONS)]
    return np.concatenate([q.reshape(len(q), -1), t.reshape(len(t), -1)], 1)


def features_to_pose(rows: np.ndarray, quats_ref: np.ndarray, translations_ref: np.ndarray):
    """Feature rows (N, D) back to (N, 43, 4) unit quaternions and (N, 43, 3) translations; the joints the
    prior does not model (root, ears) are taken from the reference arrays."""
    q = np.array(quats_ref, dtype=np.float64, copy=True)
    t = np.array(translations_ref, dtype=np.float64, copy=True)
    n_rot = 4 * len(PRIOR_JOINTS)
    qq = rows[:, :n_rot].reshape(len(rows), -1, 4)
    q[:, list(PRIOR_JOINTS)] = qq / np.linalg.norm(qq, axis=-1, keepdims=True)
    t[:, list(PRIOR_TRANSLATIONS)] = rows[:, n_rot:].reshape(len(rows), -1, 3)
    return q, t
