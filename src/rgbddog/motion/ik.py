"""Batched inverse kinematics for the dog skeleton.

A pose is parametrised as a change from the dog's neutral stance:
``R_j = N_j @ exp(omega_j)`` with omega_j masked to the joint's degrees of
freedom (skeleton.ROTATION_AXES), plus the root's rotation and position and
the shoulders' translations. Frames are solved independently and in parallel
by Levenberg-Marquardt with analytic Jacobians (numpy); temporal smoothness
comes from smoothing the targets without lag.

Units: metres, radians; body/world frame x left, y up, z forward.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.rotations import align_vectors, matrix_to_quat, matrix_to_rotvec, quat_to_matrix, rotvec_to_matrix
from ..body.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS, ROTATION_AXES, rotation_limits

SHOULDERS = (JOINT_INDEX["lShoulder"], JOINT_INDEX["rShoulder"])

# chains whose joints should bend alike when the targets leave them free
SMOOTH_CHAINS = (
    ("spine02", "neck01", "neck02", "neck03", "neck04", "head"),
    ("tailBase", "tail1", "tail2", "tail3", "tail4", "tail5", "tail6"),
    ("root", "spine01", "spine02"),
)


def dof_mask() -> np.ndarray:
    """(43, 3) 1 where a joint may rotate about the body axis x, y, z (root: 0, it has its own)."""
    m = np.zeros((NUM_JOINTS, 3))
    for j, axes in enumerate(ROTATION_AXES.values()):
        for a in axes:
            m[j, "xyz".index(a)] = 1.0
    m[0] = 0.0
    return m


@dataclass(frozen=True)
class IKWeights:
    """Weights of the IK terms; each is the squared factor of a residual next to
    joint errors in centimetres."""
    neutral: float = 1e-2        # keep free joints near the stance (per radian)
    chain: float = 1e-1          # bend chains (neck, tail, spine) smoothly
    limits: float = 1e4          # beyond the anatomical ranges (0.1 rad over costs as much as 10 cm off)
    floor: float = 1e2           # joints below the ground plane y = 0 (per cm)
    shoulder: float = 1e-1       # shoulder translation (per cm)


@dataclass(frozen=True)
class IKResult:
    """Solved motion: quats (F, 43, 4), root_pos (F, 3), translations (F, 43, 3), joints (F, 43, 3),
    omega (F, 43, 3) the masked change from the stance."""
    quats: np.ndarray
    root_pos: np.ndarray
    translations: np.ndarray
    joints: np.ndarray
    omega: np.ndarray


def _descendants() -> np.ndarray:
    """(43, 43) bool: D[i, k] when joint k is below joint i (moves when i turns)."""
    D = np.zeros((NUM_JOINTS, NUM_JOINTS), dtype=bool)
    for k in range(NUM_JOINTS):
        p = PARENTS[k]
        while p >= 0:
            D[p, k] = True
            p = PARENTS[p]
    return D


_DESC = _descendants()
_CHAIN_PAIRS = np.array([(JOINT_INDEX[c[i + 1]], JOINT_INDEX[c[i]]) for c in SMOOTH_CHAINS for i in range(len(c) - 1)])


def _fk_state(offsets, neutral_R, omega, R_root, root_pos, trans):
    """World rotations (F, 43, 3, 3) and positions (F, 43, 3) of an IK state."""
    F = len(omega)
    R_local = neutral_R[None] @ rotvec_to_matrix(omega)
    R_local[:, 0] = R_root
    G = np.empty((F, NUM_JOINTS, 3, 3))
    P = np.empty((F, NUM_JOINTS, 3))
    G[:, 0], P[:, 0] = R_local[:, 0], root_pos
    local_t = offsets[None] + trans
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        P[:, j] = P[:, p] + np.einsum("fik,fk->fi", G[:, p], local_t[:, j])
        G[:, j] = G[:, p] @ R_local[:, j]
    return G, P


def aim_init(offsets, neutral_quats, targets, target_weights, R_root, root_pos) -> np.ndarray:
    """A first guess of omega (F, 43, 3): down the tree, turn each joint so that the
    next targeted joint along its chain points where its target is. Far poses (a
    sitting dog from the standing stance) need it: LM alone stops in a local minimum."""
    from ..body.stance import MAIN_CHILD
    F, J = len(targets), NUM_JOINTS
    w = np.broadcast_to(target_weights, (F, J))
    neutral_R = quat_to_matrix(neutral_quats)
    omega = np.zeros((F, J, 3))
    mask = dof_mask()
    for j in range(1, J):
        aim = MAIN_CHILD.get(j)
        while aim is not None and not (w[:, aim] > 0).any():
            aim = MAIN_CHILD.get(aim)
        if aim is None or not (w[:, aim] > 0).all():
            continue
        G, Pos = _fk_state(offsets, neutral_R, omega, R_root, root_pos, np.zeros((F, J, 3)))
        A = align_vectors(Pos[:, aim] - Pos[:, j], targets[:, aim] - Pos[:, j])
        G_new = A @ G[:, j]
        G_parent = G[:, PARENTS[j]]
        R_local = np.swapaxes(G_parent, -1, -2) @ G_new
        omega[:, j] = matrix_to_rotvec(neutral_R[j].T[None] @ R_local) * mask[j]
    return omega


def solve_ik(offsets: np.ndarray, neutral_quats: np.ndarray, targets: np.ndarray, target_weights: np.ndarray,
             init_root_rotvec: np.ndarray | None = None, init_root_pos: np.ndarray | None = None,
             init_omega: np.ndarray | None = None, weights: IKWeights = IKWeights(),
             iterations: int = 20, floor: bool = True, full_dof: bool = False) -> IKResult:
    """Joint rotations that bring the skeleton's joints onto targets, every frame at once.

    offsets (43, 3), neutral_quats (43, 4): the dog. targets (F, 43, 3) metres
    (any value where the weight is 0), target_weights (F, 43) or (43,).
    Bone lengths stay the dog's own. Levenberg-Marquardt, one damping per
    frame, analytic Jacobians (a joint's turn moves everything below it).
    """
    F, J = len(targets), NUM_JOINTS
    offsets = np.asarray(offsets, dtype=np.float64)
    neutral_R = quat_to_matrix(neutral_quats)
    tgt = np.nan_to_num(np.asarray(targets, dtype=np.float64))
    sw = 100.0 * np.sqrt(np.broadcast_to(target_weights, (F, J)))            # residuals in cm
    mask = dof_mask()
    if full_dof:
        mask = (mask.sum(1, keepdims=True) > 0) * np.ones(3)
    lim = rotation_limits()
    lo, hi = lim.reshape(-1, 2).T
    w = weights
    active = np.flatnonzero(mask.reshape(-1))                               # free rotation components
    n_rot = len(active)
    n_par = n_rot + 3 + 3 + 6                                               # + root turn, root position, shoulders
    sh = list(SHOULDERS)
    moved_by_shoulder = [(_DESC[j] | (np.arange(J) == j)).astype(float) for j in sh]

    # constant rows of the Jacobian: chain smoothness C, shoulder size S (the rotations' prior is the identity)
    col = -np.ones(J * 3, dtype=np.int64)
    col[active] = np.arange(n_rot)
    C = np.zeros((len(_CHAIN_PAIRS) * 3, n_par))
    for r, (a, b) in enumerate(_CHAIN_PAIRS):
        for ax in range(3):
            if col[3 * a + ax] >= 0:
                C[3 * r + ax, col[3 * a + ax]] += 1.0
            if col[3 * b + ax] >= 0:
                C[3 * r + ax, col[3 * b + ax]] -= 1.0
    S = np.zeros((6, n_par))
    S[np.arange(6), n_rot + 6 + np.arange(6)] = np.sqrt(w.shoulder) * 100.0

    def residual(state):
        omega, R_root, root_pos, trans = state
        G, Pos = _fk_state(offsets, neutral_R, omega, R_root, root_pos, trans)
        om = omega.reshape(F, -1)
        parts = [(sw[..., None] * (Pos - tgt)).reshape(F, -1),
                 np.sqrt(w.neutral) * om[:, active],
                 np.sqrt(w.limits) * (np.maximum(lo - om, 0) + np.maximum(om - hi, 0))[:, active],
                 np.sqrt(w.chain) * (omega[:, _CHAIN_PAIRS[:, 0]] - omega[:, _CHAIN_PAIRS[:, 1]]).reshape(F, -1),
                 np.sqrt(w.shoulder) * 100.0 * trans[:, sh].reshape(F, -1)]
        if floor:
            parts.append(np.sqrt(w.floor) * 100.0 * np.maximum(-Pos[..., 1], 0))
        return np.concatenate(parts, 1), G, Pos

    # The rows of the priors on the rotations, the chain smoothness and the shoulder size do not change:
    # their share of J^T J is formed once. What changes (joint positions, limits, floor) is a third of the rows.
    H_const = w.chain * C.T @ C + S.T @ S
    H_const[np.arange(n_rot), np.arange(n_rot)] += w.neutral
    i_active = active // 3                                                   # the joint of each free component
    desc_active = _DESC[i_active][None, :, :, None]                         # (1, n_rot, J, 1)
    # where each of residual()'s parts ends, in its order: positions, stance, limits, chains, shoulders (floor)
    part_ends = np.cumsum([3 * J, n_rot, n_rot, len(C), 6])

    def normal_equations(G, Pos, omega, r):
        """-> (J^T J, J^T r) of the residual's Jacobian (F, P, P), (F, P), from its varying rows and the
        constant ones. d p_k / d(turn of joint i about its own axis a) = (G_i e_a) x (p_k - p_i), k below i."""
        axes = np.swapaxes(G, -1, -2).reshape(F, J * 3, 3)[:, active]       # (F, n_rot, 3)
        rel = Pos[:, None, :, :] - Pos[:, i_active, None, :]                # (F, n_rot, J, 3)
        d_rot = (np.cross(axes[:, :, None, :], rel) * desc_active).reshape(F, n_rot, -1)
        d_root_turn = np.cross(np.eye(3)[None, :, None, :], (Pos - Pos[:, :1])[:, None])
        d_root_pos = np.broadcast_to(np.eye(3)[None, :, None, :], (F, 3, J, 3))
        d_sh = np.stack([np.swapaxes(G[:, PARENTS[j]], -1, -2)[:, :, None, :] * m[None, None, :, None]
                         for j, m in zip(sh, moved_by_shoulder)], 1)        # (F, 2, 3, J, 3)
        Jpos = np.concatenate([d_rot, d_root_turn.reshape(F, 3, -1), d_root_pos.reshape(F, 3, -1),
                               d_sh.reshape(F, 6, -1)], 1).transpose(0, 2, 1)   # (F, 3J, P)
        r_pos, r_stance, r_lim, r_chain, r_sh, r_floor = np.split(r, part_ends, axis=1)
        rows, res = [np.repeat(sw, 3, axis=1)[..., None] * Jpos], [r_pos]
        if floor:
            below = (Pos[..., 1] < 0).astype(float)
            rows.append(-np.sqrt(w.floor) * 100.0 * below[..., None] * Jpos[:, 1::3])
            res.append(r_floor)
        Jv = np.concatenate(rows, 1)
        H = np.swapaxes(Jv, 1, 2) @ Jv + H_const
        g = np.einsum("frp,fr->fp", Jv, np.concatenate(res, 1))
        om = omega.reshape(F, -1)[:, active]
        sign = np.where(om < lo[active], -1.0, 0.0) + np.where(om > hi[active], 1.0, 0.0)
        H[:, np.arange(n_rot), np.arange(n_rot)] += w.limits * sign * sign
        g[:, :n_rot] += np.sqrt(w.neutral) * r_stance + np.sqrt(w.limits) * sign * r_lim
        g += r_chain @ (np.sqrt(w.chain) * C) + r_sh @ S
        return H, g

    def apply(step, state):
        omega, R_root, root_pos, trans = state
        d = np.zeros((F, J * 3))
        d[:, active] = step[:, :n_rot]
        omega = matrix_to_rotvec(rotvec_to_matrix(omega) @ rotvec_to_matrix(d.reshape(F, J, 3))) * mask
        R_root = rotvec_to_matrix(step[:, n_rot:n_rot + 3]) @ R_root
        trans = trans.copy()
        trans[:, sh] += step[:, n_rot + 6:].reshape(F, 2, 3)
        return omega, R_root, root_pos + step[:, n_rot + 3:n_rot + 6], trans

    R_root0 = rotvec_to_matrix(np.zeros((F, 3)) if init_root_rotvec is None else np.asarray(init_root_rotvec)) @ neutral_R[0]
    root_pos0 = tgt[:, 0].copy() if init_root_pos is None else np.asarray(init_root_pos, dtype=np.float64).copy()
    omega0 = (aim_init(offsets, neutral_quats, tgt, target_weights, R_root0, root_pos0) if init_omega is None
              else np.asarray(init_omega, dtype=np.float64) * mask)
    state = (omega0, R_root0, root_pos0, np.zeros((F, J, 3)))
    r, G, Pos = residual(state)
    cost = (r * r).sum(1)
    mu = np.full(F, 1e-3)
    eye = np.eye(n_par)
    for _ in range(iterations):
        H, g = normal_equations(G, Pos, state[0], r)
        step = -np.linalg.solve(H + mu[:, None, None] * (H * eye + 1e-3 * eye), g[..., None])[..., 0]
        cand = apply(step, state)
        r_new, G_new, Pos_new = residual(cand)
        cost_new = (r_new * r_new).sum(1)
        ok = cost_new < cost
        sel = lambda new, old: np.where(ok.reshape((F,) + (1,) * (old.ndim - 1)), new, old)
        state = tuple(sel(n, o) for n, o in zip(cand, state))
        r, G, Pos = sel(r_new, r), sel(G_new, G), sel(Pos_new, Pos)
        drop = (cost - np.where(ok, cost_new, cost)) / np.maximum(cost, 1e-12)
        cost = np.where(ok, cost_new, cost)
        mu = np.clip(np.where(ok, mu * 0.3, mu * 10.0), 1e-9, 1e9)
        if ((ok & (drop < 1e-4)) | (mu >= 1e9)).all():
            break
    omega, R_root, root_pos, trans = state
    R_local = neutral_R[None] @ rotvec_to_matrix(omega)
    R_local[:, 0] = R_root
    return IKResult(matrix_to_quat(R_local), root_pos, trans, Pos, omega)


def solve_ik_windows(offsets, neutral_quats, targets, target_weights, init_root_rotvec=None, init_root_pos=None,
                     init_omega=None, window: int = 200, progress=None, **kwargs) -> IKResult:
    """`solve_ik` in windows of frames (bounded memory: the Jacobians of a
    window); `progress(done_frames, total_frames)` is called after each."""
    F = len(targets)
    w_all = np.broadcast_to(target_weights, (F, NUM_JOINTS))
    parts = []
    for start in range(0, F, window):
        sl = slice(start, min(F, start + window))
        pick = lambda a: None if a is None else a[sl]
        parts.append(solve_ik(offsets, neutral_quats, targets[sl], w_all[sl], pick(init_root_rotvec),
                              pick(init_root_pos), pick(init_omega), **kwargs))
        if progress is not None:
            progress(sl.stop, F)
    return IKResult(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                      ("quats", "root_pos", "translations", "joints", "omega")))
