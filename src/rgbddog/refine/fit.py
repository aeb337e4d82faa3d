"""Fit the pose prior to predicted joints (paper Sec. 3.4.1, Eq. 1; supplementary "Joint-specific Weights").

    L(X, R, T, t) = sum_b g_b |j_b - F(X, R, T, t)_b|  +  lambda * sum_b g_b |Phi(j_b) - Phi(F_b)|

j: the network's joints (camera frame, metres; OpenCV axes x right, y down, z forward), Phi: the
projection, F: the dog's forward kinematics of the prior's decoded rotations (X: latents), the root
rotation R, root translation T and shoulder translations t. Our choices where the paper is silent:

- Both terms are weighted means (divided by sum g), and the 2D residual is turned into metres at the
  joint's depth (pixels * z / f), so lambda is unit-free; the residuals are |.| (not squared), as Eq. 1,
  smoothed by a 1 mm epsilon.
- W2 = clip(1 / (|L - L_N| / L), 0, 1) per bone (L: the dog's bone length, L_N: this frame's
  predicted), given to the bone's child joint: "the inverse of the deviation, capped to [0, 1]" read
  literally, so only bones more than 100% off lose weight. The other reading, 1 - deviation,
  measured no better on network predictions and worse on noisy joints (docs/prior.md).
- Stages: (1) the 50 k-means centres of the root latent space, each posed by the best root rotation
  about the predicted root (weighted Kabsch, translation fixed), keep the best; (2) Adam on the root
  latent and root rotation; (3) Adam on every leaf latent (started from the root's decoding), root
  rotation, root translation and shoulder translations.
- Frames are fitted as a batch (Adam is element-wise, so this is the same as one at a time), or in
  order with a warm start from the previous frame. The optional temporal term (the paper had none),
  `temporal * mean_b |F_b(t) - F_b(t-1)|`, ties each frame to the previous fit when warm-starting, and
  couples the whole sequence (both neighbours) when batched. Both are measured in docs/prior.md.
- A frame with NaN or collapsed joints (spread under 2 cm) is not fitted: it is flagged, its output is
  NaN, and a warm start begins afresh after it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..body.dog import Dog
from ..body.kinematics import forward_kinematics_matrices_torch, linear_blend_skinning_torch
from ..body.rotations import best_rotation, quat_to_matrix_torch, rotvec_to_matrix_torch
from ..body.skeleton import W1, bone_lengths
from ..framestore import block_rows
from ..prior.features import PRIOR_JOINTS, PRIOR_TRANSLATIONS
from ..prior.pose_prior import PosePrior, PriorDecoder
from .config import FitConfig


SHOULDER_SLIDE_M = 0.03


def adam(params: list, closure, iters: int, lr: float) -> None:
    """`iters` steps of Adam on params (tensors with requires_grad) minimising closure().sum(), in place.
    torch.optim.Adam's update with its defaults, written out (tests/refine/test_fit.py compares the two):
    the first torch.optim optimizer of a process imports torch._dynamo, ~3.7 s of a cold predict's ~15 s
    on a 2-core CPU. One step count for all params (torch counts per parameter with a gradient; every
    parameter of the fit has one each step)."""
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    moments = [(torch.zeros_like(p), torch.zeros_like(p)) for p in params]
    for t in range(1, iters + 1):
        for p in params:
            p.grad = None
        closure().sum().backward()
        with torch.no_grad():
            for p, (m, v) in zip(params, moments):
                if p.grad is None:
                    continue
                m.lerp_(p.grad, 1 - beta1)
                v.mul_(beta2).addcmul_(p.grad, p.grad, value=1 - beta2)
                denom = (v.sqrt() / (1 - beta2 ** t) ** 0.5).add_(eps)
                p.addcdiv_(m, denom, value=-lr / (1 - beta1 ** t))


@dataclass(frozen=True)
class FitResult:
    """Per frame (F): joints (F, 43, 3) camera frame m; local rotations (F, 43, 4) with quats[:, 0] the root's
    rotation body -> camera (the root's position is joints_cam[:, 0]); translations (F, 43, 3); loss (F,) weighted mean joint
    distance (m, the Eq. 1 value); flagged (F,) frames not fitted (NaN / collapsed input)."""
    joints_cam: np.ndarray
    quats: np.ndarray
    translations: np.ndarray
    loss: np.ndarray
    flagged: np.ndarray


def _leg_swaps() -> tuple[np.ndarray, ...]:
    """Joint permutations: none, front legs exchanged, hind legs exchanged, both."""
    from ..body.skeleton import LEG_CHAINS, NUM_JOINTS
    (lf, rf), (lh, rh) = LEG_CHAINS
    perms = []
    for chains in ((), ((lf, rf),), ((lh, rh),), ((lf, rf), (lh, rh))):
        p = np.arange(NUM_JOINTS)
        for lc, rc in chains:
            p[lc + rc] = rc + lc
        perms.append(p)
    return tuple(perms)


LEG_SWAPS = _leg_swaps()


def joint_weights(joints_cam: np.ndarray, dog_bone_lengths: np.ndarray | None) -> np.ndarray:
    """W1 x W2 (F, 43) for predicted joints (F, 43, 3) and the dog's (42,) bone lengths (None: W1 alone)."""
    if dog_bone_lengths is None:
        return np.tile(W1, (len(joints_cam), 1))
    dev = np.abs(dog_bone_lengths - bone_lengths(joints_cam)) / np.maximum(dog_bone_lengths, 1e-4)
    w2 = np.ones(joints_cam.shape[:2])
    w2[:, 1:] = np.clip(1.0 / np.maximum(np.nan_to_num(dev, nan=np.inf), 1e-6), 0.0, 1.0)
    return W1 * w2


def bad_frames(joints_cam: np.ndarray) -> np.ndarray:
    """(F,) True where the prediction has a NaN/inf or has collapsed (joints within 2 cm of their mean).
    Block by block, so that a stored (memory-mapped) sequence stays unresident."""
    out = np.zeros(len(joints_cam), bool)
    for s, (j,) in block_rows(joints_cam):
        finite = np.isfinite(j).all((1, 2))
        j = np.nan_to_num(j)
        out[s] = ~finite | (np.linalg.norm(j - j.mean(1, keepdims=True), axis=-1).max(1) < 0.02)
    return out


class PriorFitter:
    """Fits one dog (its skeleton, stance and mesh) through one prior to predicted joints."""

    def __init__(self, prior: PosePrior, dog: Dog, cfg: FitConfig = FitConfig(), mesh_vertices: int = 1200):
        self.cfg = cfg
        self.dec = PriorDecoder(prior)
        self.offsets = torch.from_numpy(np.asarray(dog.offsets, np.float32))
        self.bone_lengths = dog.bone_lengths
        # joints the prior does not model (root, ears, end sites) keep the dog's neutral rotations
        self.neutral_R = quat_to_matrix_torch(torch.from_numpy(np.asarray(dog.neutral_quats, np.float32)))
        # a fixed vertex subset for the mesh term (LBS of every vertex at every step would dominate the cost)
        step = max(1, len(dog.vertices_common) // mesh_vertices)
        self.dog = dog
        self.vsub = np.arange(0, len(dog.vertices_common), step)
        self.v_rest = torch.from_numpy(dog.vertices_common[self.vsub].astype(np.float32))
        self.v_weights = torch.from_numpy(dog.weights[self.vsub].astype(np.float32))
        self.rest_joints = torch.from_numpy(dog.rest_joints.astype(np.float32))
        self.rot_idx = torch.tensor(PRIOR_JOINTS)
        self.tr_idx = torch.tensor(PRIOR_TRANSLATIONS)
        self.n_rot = 4 * len(PRIOR_JOINTS)
        self.candidates = self._candidates(cfg.candidates)
        with torch.no_grad():
            leaves = self.dec.leaves_from_root(self.candidates)
            self.cand_local = self.pose(leaves, torch.eye(3).expand(len(self.candidates), 3, 3),
                                        torch.zeros(len(self.candidates), 3))[0].numpy().astype(np.float64)

    def _candidates(self, k: int) -> torch.Tensor:
        from scipy.cluster.vq import kmeans2
        x = self.dec.latents["root"].numpy().astype(np.float64)
        centres, _ = kmeans2(x, min(k, len(x)), seed=0, minit="++")
        return torch.from_numpy(centres.astype(np.float32))

    def pose(self, leaves: dict, R: torch.Tensor, T: torch.Tensor, dt: torch.Tensor | None = None):
        """Leaf latents, root rotations (B, 3, 3), root positions (B, 3), free shoulder parameters
        (B, len(PRIOR_TRANSLATIONS), 3), added to the prior's shoulder translations as SHOULDER_SLIDE_M x tanh
        (a shoulder blade slides a few cm; unbounded, noisy joints drag it anywhere) -> (joints (B, 43, 3), local rotations (B, 43, 3, 3), translations (B, 43, 3),
        transforms (B, 43, 4, 4))."""
        feats = self.dec.features(leaves)
        B = feats.shape[0]
        rot = self.neutral_R.expand(B, -1, -1, -1).clone()
        rot[:, self.rot_idx] = quat_to_matrix_torch(feats[:, :self.n_rot].reshape(B, -1, 4))
        rot[:, 0] = R
        trans = torch.zeros(B, 43, 3)
        shoulder = feats[:, self.n_rot:].reshape(B, -1, 3)
        trans[:, self.tr_idx] = shoulder if dt is None else shoulder + SHOULDER_SLIDE_M * torch.tanh(dt)
        joints, transforms = forward_kinematics_matrices_torch(self.offsets, rot, T, trans)
        return joints, rot, trans, transforms

    def vertices(self, transforms: torch.Tensor) -> torch.Tensor:
        """(B, 43, 4, 4) -> the skinned vertex subset (B, Vs, 3), camera frame."""
        return linear_blend_skinning_torch(self.v_rest, self.v_weights, transforms, self.rest_joints)

    def _loss(self, joints, target, uv, w, cam, prev=None, chain=False):
        """Per-frame Eq. 1 value (B,): weighted mean 3D distance + lambda * weighted mean 2D distance (m).
        With cfg.temporal: + temporal * mean joint distance to `prev` (B, 43, 3) (warm start), or, with
        chain (the B rows are consecutive frames), to the row before."""
        fx, fy, cx, cy = cam
        d3 = torch.sqrt(((joints - target) ** 2).sum(-1) + 1e-6)
        z = joints[..., 2].clamp_min(0.05)
        proj = torch.stack([fx * joints[..., 0] / z + cx, fy * joints[..., 1] / z + cy], -1)
        scale = target[..., 2:3].clamp_min(0.05) / torch.tensor([fx, fy])
        d2 = torch.sqrt((((proj - uv) * scale) ** 2).sum(-1) + 1e-6)
        wsum = w.sum(-1)
        loss = (w * d3).sum(-1) / wsum + self.cfg.lambda_2d * (w * d2).sum(-1) / wsum
        if self.cfg.temporal > 0 and prev is not None:
            loss = loss + self.cfg.temporal * torch.sqrt(((joints - prev) ** 2).sum(-1) + 1e-6).mean(-1)
        elif self.cfg.temporal > 0 and chain and len(joints) > 1:
            step = torch.sqrt(((joints[1:] - joints[:-1]) ** 2).sum(-1) + 1e-6).mean(-1)
            loss = loss + self.cfg.temporal * torch.cat([step[:1] * 0, step])
        return loss

    def candidate_errors(self, target: np.ndarray, w: np.ndarray):
        """Stage 1's search: every k-means candidate posed by its best rotation about the predicted root
        (weighted Kabsch, translation fixed). -> (rotations (B, C, 3, 3), weighted mean errors (B, C) m)."""
        src = self.cand_local                                            # (C, 43, 3) about the root
        dst = target - target[:, :1]                                     # (B, 43, 3)
        R = best_rotation(np.einsum("bj,cjx,bjy->bcxy", w, src, dst))   # (B, C, 3, 3)
        posed = np.einsum("bcxy,cjy->bcjx", R, src)
        err = (w[:, None] * np.linalg.norm(posed - dst[:, None], axis=-1)).sum(-1) / w.sum(-1)[:, None]
        return R, err

    def init_root(self, target: np.ndarray, w: np.ndarray):
        """Stage 1 for B frames: the best candidate and its rotation -> (root latents (B, 3), rotations (B, 3, 3))."""
        R, err = self.candidate_errors(target, w)
        best = err.argmin(1)
        return self.candidates[best].clone(), torch.from_numpy(R[np.arange(len(best)), best].astype(np.float32))

    def choose_leg_order(self, target: np.ndarray) -> np.ndarray:
        """The network often exchanges the left and right legs. For each frame (B, 43, 3), the permutation
        of LEG_SWAPS under which the best stage-1 candidate fits best -> (B,) indices into LEG_SWAPS."""
        errs = [self.candidate_errors(target[:, p], joint_weights(target[:, p], self.bone_lengths))[1].min(1)
                for p in LEG_SWAPS]
        return np.argmin(np.stack(errs, 1), 1)

    def fit_batch(self, target, uv, w, cam, init=None, prev=None, match=None, iters=None):
        """Stages 1-3 (or only 3 from `init`) for B frames at once -> (state dict, Eq. 1 loss (B,)).
        match = (vertex indices (B, K), points (B, K, 3), pair weights (B,)) adds the mesh term."""
        target_t, uv_t, w_t = (torch.from_numpy(np.asarray(a, np.float32)) for a in (target, uv, w))
        B = len(target)
        if init is None:
            x_root, R0 = self.init_root(target, w)
            T = target_t[:, 0].clone()
            omega = torch.zeros(B, 3, requires_grad=True)
            x_root.requires_grad_(True)

            def stage2():
                R = R0 @ rotvec_to_matrix_torch(omega)
                return self._loss(self.pose(self.dec.leaves_from_root(x_root), R, T)[0], target_t, uv_t, w_t, cam)
            adam([x_root, omega], stage2, self.cfg.iters_root, self.cfg.lr)
            with torch.no_grad():
                leaves = {k: v.clone() for k, v in self.dec.leaves_from_root(x_root).items()}
                R0 = R0 @ rotvec_to_matrix_torch(omega)
            iters = self.cfg.iters_leaves
        else:
            leaves, R0, T = ({k: v.clone() for k, v in init["leaves"].items()}, init["R"].clone(), init["T"].clone())
            iters = self.cfg.iters_warm if iters is None else iters
        omega = torch.zeros(B, 3, requires_grad=True)
        T = T.clone().requires_grad_(True)
        dt = (torch.zeros(B, len(PRIOR_TRANSLATIONS), 3) if init is None else init["dt"].clone()).requires_grad_(True)
        for v in leaves.values():
            v.requires_grad_(True)
        prev_t = None if prev is None else torch.from_numpy(np.asarray(prev, np.float32))

        def stage3():
            joints, _, _, transforms = self.pose(leaves, R0 @ rotvec_to_matrix_torch(omega), T, dt)
            loss = self._loss(joints, target_t, uv_t, w_t, cam, prev_t, chain=True)
            if match is not None:
                loss = loss + self.cfg.mesh_weight * self._mesh_term(transforms, *match)
            return loss
        adam([*leaves.values(), omega, T, dt], stage3, iters, self.cfg.lr)
        with torch.no_grad():
            R = R0 @ rotvec_to_matrix_torch(omega)
            joints, rot, trans, transforms = self.pose(leaves, R, T, dt)
            loss = self._loss(joints, target_t, uv_t, w_t, cam)
            mesh = None if match is None else self._mesh_term(transforms, *match)
        state = {"leaves": {k: v.detach() for k, v in leaves.items()}, "R": R, "T": T.detach(), "dt": dt.detach(),
                 "joints": joints, "rot": rot, "trans": trans, "transforms": transforms, "mesh": mesh}
        return state, loss.numpy()

    def _mesh_term(self, transforms, vidx, pts, pw):
        """Mean distance (B,) of the matched subset vertices to their cloud points (0 where no match)."""
        v = self.vertices(transforms)
        vm = torch.gather(v, 1, vidx[..., None].expand(-1, -1, 3))
        return pw * torch.sqrt(((vm - pts) ** 2).sum(-1) + 1e-6).mean(-1)

    def match(self, transforms: torch.Tensor, clouds, seed: int = 0):
        """Algorithm 3 matches of the posed vertex subset to each frame's cloud, K sampled per frame
        -> (vertex indices (B, K), points (B, K, 3), weights (B,): 0 for frames without cloud or matches)."""
        from ..body.mesh import vertex_normals
        from .mesh_align import mesh_cloud_pairs
        from ..body.kinematics import linear_blend_skinning
        rng = np.random.default_rng(seed)
        K = self.cfg.mesh_pairs
        full = linear_blend_skinning(self.dog.vertices_common, self.dog.weights, transforms.numpy().astype(np.float64),
                                     self.dog.rest_joints)
        vidx, pts, pw = np.zeros((len(full), K), np.int64), np.zeros((len(full), K, 3), np.float32), np.zeros(len(full), np.float32)
        for b, verts in enumerate(full):
            if clouds[b] is None or len(clouds[b].points) == 0:
                continue
            nrm = vertex_normals(verts, self.dog.faces)[self.vsub]
            vi, pi = mesh_cloud_pairs(verts[self.vsub], nrm, clouds[b], self.cfg.mesh_mutual)
            if len(vi) == 0:
                continue
            pick = rng.integers(len(vi), size=K)
            vidx[b], pts[b], pw[b] = vi[pick], clouds[b].points[pi[pick]], 1.0
        return torch.from_numpy(vidx), torch.from_numpy(pts), torch.from_numpy(pw)

    def refine_with_mesh(self, state, target, uv, w, cam, clouds):
        """Methods 2-5: match, re-fit with the mesh term, repeat (at most mesh_rounds) while the batch's
        objective falls by at least 5% -> (state, Eq. 1 loss (B,))."""
        best, best_obj, loss = state, None, None
        for r in range(self.cfg.mesh_rounds):
            m = self.match(best["transforms"], clouds, seed=r)
            new, new_loss = self.fit_batch(target, uv, w, cam, init=best, match=m, iters=self.cfg.mesh_iters)
            obj = float((new_loss + self.cfg.mesh_weight * new["mesh"].numpy()).mean())
            if best_obj is not None and obj > 0.95 * best_obj:
                if obj < best_obj:
                    best, loss = new, new_loss
                break
            best, best_obj, loss = new, obj, new_loss
        return best, loss

    def fit(self, joints_cam: np.ndarray, uv: np.ndarray, cam, weights: np.ndarray | None = None,
            clouds=None, batch: int = 64, progress=None) -> FitResult:
        """Predicted joints (F, 43, 3) camera m, pixels (F, 43, 2), cam = (fx, fy, cx, cy) -> FitResult.
        clouds: per frame a `mesh_align.DepthCloud` (or None) to also align the mesh to the depth."""
        from ..body.rotations import matrix_to_quat
        F = len(joints_cam)
        flagged = bad_frames(joints_cam)
        if self.cfg.leg_swap_check:
            order = np.zeros(F, np.int64)
            order[~flagged] = self.choose_leg_order(joints_cam[~flagged])
            perms = np.stack(LEG_SWAPS)[order]                               # (F, 43)
            joints_cam = np.take_along_axis(joints_cam, perms[..., None], 1)
            uv = np.take_along_axis(uv, perms[..., None], 1)
        if weights is None:
            w = joint_weights(np.nan_to_num(joints_cam), self.bone_lengths if self.cfg.bone_weights else None)
        else:
            w = weights
        out_j = np.full((F, 43, 3), np.nan)
        out_q = np.full((F, 43, 4), np.nan)
        out_t = np.full((F, 43, 3), np.nan)
        out_l = np.full(F, np.nan)
        good = np.flatnonzero(~flagged)

        def store(idx, state, loss):
            out_j[idx] = state["joints"].numpy()
            out_q[idx] = matrix_to_quat(state["rot"].numpy().astype(np.float64))
            out_t[idx] = state["trans"].numpy()
            out_l[idx] = loss

        if not self.cfg.warm_start:
            if self.cfg.temporal > 0:
                batch = max(batch, len(good))          # the temporal term couples the whole sequence
            for k in range(0, len(good), batch):
                idx = good[k:k + batch]
                state, loss = self.fit_batch(joints_cam[idx], uv[idx], w[idx], cam)
                if clouds is not None:
                    state, loss = self.refine_with_mesh(state, joints_cam[idx], uv[idx], w[idx], cam,
                                                        [clouds[i] for i in idx])
                store(idx, state, loss)
                if progress:
                    progress(min(k + batch, len(good)), len(good))
        else:
            state = None
            for f in range(F):
                if flagged[f]:
                    state = None                      # the next good frame starts cold
                    continue
                sl = slice(f, f + 1)
                init = None
                if state is not None:                 # previous solution, moved with the predicted root
                    init = dict(state, T=state["T"] + torch.from_numpy((joints_cam[f, 0] - last_root).astype(np.float32)))
                prev = None if state is None else state["joints"].numpy()
                new, loss = self.fit_batch(joints_cam[sl], uv[sl], w[sl], cam, init=init, prev=prev)
                if init is not None and loss[0] > self.cfg.warm_restart * last_loss:
                    new, loss = self.fit_batch(joints_cam[sl], uv[sl], w[sl], cam)   # lost track: start cold
                state, last_loss = new, loss[0]
                if clouds is not None:
                    state, loss = self.refine_with_mesh(state, joints_cam[sl], uv[sl], w[sl], cam, [clouds[f]])
                last_root = joints_cam[f, 0]
                store([f], state, loss)
                if progress:
                    progress(f + 1, F)
        return FitResult(out_j, out_q, out_t, out_l, flagged)
