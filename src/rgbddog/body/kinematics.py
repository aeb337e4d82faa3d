"""Forward kinematics and linear blend skinning, batched, in numpy and torch.

Conventions (see `rgbddog.body.skeleton`): metres, body frame x left, y up,
z forward; unit quaternions scalar first (w, x, y, z). Local rotations are
relative to the rest pose, whose joint frames are all aligned with the body
frame, so the rest pose is ``offsets`` with identity rotations.

Shapes: B = batch, J = 43 joints, V = mesh vertices.
- offsets (J, 3): joint j's rest position minus its parent's (offsets[0] = rest
  root position, used only by `rest_joints`).
- quats (B, J, 4): local rotation of each joint; quats[:, 0] is the root's
  global rotation.
- translations (B, J, 3) or None: extra local translation of joint j in its
  parent's frame (non-zero only for the shoulders and ear bases).
- root_pos (B, 3): global position of the root.
"""
from __future__ import annotations

import numpy as np
import torch

from .rotations import axis_angle_to_quat, quat_to_matrix, quat_to_matrix_torch
from .skeleton import PARENTS


def rest_joints(offsets: np.ndarray, parents: np.ndarray = PARENTS) -> np.ndarray:
    """(J, 3) offsets -> (J, 3) rest joint positions (cumulative sums down the tree)."""
    joints = np.zeros_like(np.asarray(offsets, dtype=np.float64))
    for j, p in enumerate(parents):
        joints[j] = offsets[j] if p < 0 else joints[p] + offsets[j]
    return joints


def offsets_from_joints(joints: np.ndarray, parents: np.ndarray = PARENTS) -> np.ndarray:
    """Inverse of `rest_joints`: (J, 3) rest positions -> (J, 3) offsets."""
    joints = np.asarray(joints, dtype=np.float64)
    offsets = joints.copy()
    offsets[1:] = joints[1:] - joints[parents[1:]]
    return offsets


def as_quats(rotations: np.ndarray) -> np.ndarray:
    """Accept (..., 4) quaternions or (..., 3) axis-angle; return quaternions."""
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.shape[-1] == 3:
        return axis_angle_to_quat(rotations)
    if rotations.shape[-1] == 4:
        return rotations
    raise ValueError(f"rotations must end in 3 (axis-angle) or 4 (quaternion), got {rotations.shape}")


def forward_kinematics(offsets, quats, root_pos, translations=None, parents=PARENTS):
    """Numpy FK. Returns (joints (B, J, 3), transforms (B, J, 4, 4) local-to-world)."""
    quats = as_quats(quats)
    if quats.ndim == 2:
        quats = quats[None]
    B, J = quats.shape[:2]
    rot_local = quat_to_matrix(quats)                       # (B, J, 3, 3)
    local_t = np.broadcast_to(np.asarray(offsets, dtype=np.float64), (B, J, 3)).copy()
    if translations is not None:
        local_t += np.broadcast_to(translations, (B, J, 3))
    rot = np.empty((B, J, 3, 3))
    pos = np.empty((B, J, 3))
    rot[:, 0] = rot_local[:, 0]
    pos[:, 0] = np.broadcast_to(np.asarray(root_pos, dtype=np.float64), (B, 3))
    for j in range(1, J):
        p = parents[j]
        pos[:, j] = pos[:, p] + np.einsum("bij,bj->bi", rot[:, p], local_t[:, j])
        rot[:, j] = rot[:, p] @ rot_local[:, j]
    transforms = np.zeros((B, J, 4, 4))
    transforms[..., :3, :3] = rot
    transforms[..., :3, 3] = pos
    transforms[..., 3, 3] = 1.0
    return pos, transforms


def forward_kinematics_torch(offsets, quats, root_pos, translations=None, parents=PARENTS):
    """Differentiable torch FK; same arguments and returns as `forward_kinematics`.

    quats (B, J, 4) need not be normalised (they are normalised here), so an
    optimiser may treat them as free parameters.
    """
    return forward_kinematics_matrices_torch(offsets, quat_to_matrix_torch(quats), root_pos, translations, parents)


def tree_levels(parents: np.ndarray = PARENTS) -> tuple[np.ndarray, ...]:
    """Joints grouped by depth in the tree (level 1 = the root's children, ...): one FK step per level."""
    depth = np.zeros(len(parents), dtype=np.int64)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + 1
    return tuple(np.flatnonzero(depth == d) for d in range(1, depth.max() + 1))


def forward_kinematics_matrices_torch(offsets, rot_local, root_pos, translations=None, parents=PARENTS):
    """Torch FK from local rotation matrices rot_local (B, J, 3, 3); returns (joints, transforms).

    All joints of one tree level are placed in one batched step (10 steps for the dog, not 42)."""
    B, J = rot_local.shape[:2]
    local_t = offsets.to(rot_local).expand(B, J, 3)
    if translations is not None:
        local_t = local_t + translations
    rot = torch.zeros_like(rot_local).index_copy(1, torch.tensor([0]), rot_local[:, :1])
    pos = torch.zeros(B, J, 3, dtype=rot_local.dtype, device=rot_local.device)
    pos = pos.index_copy(1, torch.tensor([0]), root_pos.to(rot_local).expand(B, 3)[:, None])
    for idx in tree_levels(np.asarray(parents)):
        i, p = torch.from_numpy(idx), torch.from_numpy(np.asarray(parents)[idx])
        rp = rot[:, p]
        pos = pos.index_copy(1, i, pos[:, p] + (rp @ local_t[:, i, :, None])[..., 0])
        rot = rot.index_copy(1, i, rp @ rot_local[:, i])
    top = torch.cat([rot, pos[..., None]], -1)
    bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=rot.dtype, device=rot.device).expand(B, J, 1, 4)
    return pos, torch.cat([top, bottom], -2)


def skinning_matrices(transforms: np.ndarray, rest_joint_pos: np.ndarray) -> np.ndarray:
    """Posed transforms (B, J, 4, 4) and rest joint positions (J, 3) -> (B, J, 3, 4).

    Rest frames are pure translations (identity rotations), so the inverse
    bind matrix of joint j is a translation by -rest_joint_pos[j].
    """
    rot = transforms[..., :3, :3]
    t = transforms[..., :3, 3] - np.einsum("bjik,jk->bji", rot, rest_joint_pos)
    return np.concatenate([rot, t[..., None]], -1)


def linear_blend_skinning(vertices_rest, weights, transforms, rest_joint_pos):
    """Numpy LBS.

    vertices_rest (V, 3), weights (V, J) rows summing to 1, transforms
    (B, J, 4, 4) from FK, rest_joint_pos (J, 3). Returns (B, V, 3).
    """
    A = skinning_matrices(transforms, np.asarray(rest_joint_pos, dtype=np.float64))
    B, J = A.shape[:2]
    # one BLAS matmul blends all frames: (V, J) @ (J, B*12)
    blended = (weights @ A.transpose(1, 0, 2, 3).reshape(J, B * 12)).reshape(-1, B, 3, 4)
    v = np.asarray(vertices_rest, dtype=np.float64)[:, None, :]      # (V, 1, 3)
    out = blended[..., 3].copy()
    for k in range(3):
        out += blended[..., k] * v[..., k:k + 1]
    return out.transpose(1, 0, 2)


def linear_blend_skinning_torch(vertices_rest, weights, transforms, rest_joint_pos):
    """Differentiable torch LBS; same shapes as `linear_blend_skinning`."""
    rot = transforms[..., :3, :3]
    t = transforms[..., :3, 3] - torch.einsum("bjik,jk->bji", rot, rest_joint_pos.to(rot))
    A = torch.cat([rot, t[..., None]], -1)                      # (B, J, 3, 4)
    blended = torch.einsum("vj,bjik->bvik", weights.to(rot), A)
    return torch.einsum("bvij,vj->bvi", blended[..., :3], vertices_rest.to(rot)) + blended[..., 3]
