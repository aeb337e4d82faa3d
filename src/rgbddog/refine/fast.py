"""A fast refinement for the real-time profile (issue 18): a linear pose prior and the dog's bones held to
one set of lengths, a few ms per frame, numpy only, no optimiser.

1. with the dog (`sequence.choose_dog`'s: estimated from the predicted bones, a preset or a shape.json),
   each frame fitted by a linear pose basis: the pose prior's training poses (`PosePrior.rows`) posed on
   that dog, their first `pose_components` principal components (`PoseBasis`); per frame the basis
   coefficients (unit Gaussian prior, the joints' noise `pose_noise_m`) and the rigid motion, weighted by
   W1 x score, by alternating a Kabsch and a linear solve; the fit then blended with the network as
   predict blends the H-GPLVM fit (`sequence.blend_with_network`: the network where the two agree);
2. the sequence's bone lengths: per bone the median over usable frames (`shape.sequence_bone_lengths`'s
   rule), each left/right pair of bones given one length (the mean of the two sides' medians: a dog is
   symmetric, and the side seen better steadies the other);
3. with the frame rate, a scores-weighted temporal smoothing (`smooth_s`, seconds: a Gaussian over
   neighbouring frames in the batch form, its causal counterpart, an exponential average, online);
4. every frame's joints re-solved to those lengths: position-based constraint projection over all
   frames and bones at once (Jacobi iterations: each bone moves its two joints along the bone to its
   length, split by the joints' inverse confidence, so a confident joint moves less; per joint the
   corrections of its bones averaged), `FastConfig.iters` iterations of `FastConfig.stiffness`.

`fast_refine` is the batch form (a whole sequence, as `rgbddog predict` has it); `FastRefiner` the
online form (frame at a time, causal), whose bone lengths are the running median of the frames so far.

Joints: camera frame (OpenCV axes x right, y down, z forward), metres; the refinement does not depend on
the frame (bone lengths, moves along bones and the rigidly aligned basis are rigid-invariant). Scores:
the network's per-joint peak heights (about 1 = confident; `net.infer.NetworkJoints.score`). Frames with
NaN or collapsed joints (`fit.bad_frames`) pass through unchanged and never count towards the lengths.
Measured in docs/prior.md ("Fast refinement (issue 18)").
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..body.skeleton import MIRROR, NUM_JOINTS, PARENTS, bone_lengths
from ..errors import InputError
from .fit import bad_frames

#: bone b (0..41) runs from joint PARENTS[b + 1] to joint b + 1; its mirror bone (the other side's, or itself)
BONE_CHILD = np.arange(1, NUM_JOINTS)
BONE_PARENT = PARENTS[1:]
BONE_MIRROR = MIRROR[1:] - 1
#: incidence (43, 42): +1 where the joint is the bone's child, and the joint's number of bones (43,)
_CHILD_OF = np.zeros((NUM_JOINTS, NUM_JOINTS - 1))
_CHILD_OF[BONE_CHILD, np.arange(NUM_JOINTS - 1)] = 1.0
_PARENT_OF = np.zeros((NUM_JOINTS, NUM_JOINTS - 1))
_PARENT_OF[BONE_PARENT, np.arange(NUM_JOINTS - 1)] = 1.0
_DEGREE = (_CHILD_OF + _PARENT_OF).sum(1)
_BONE_DIFF = (_CHILD_OF - _PARENT_OF).T                                    # (42, 43): bone vectors = _BONE_DIFF @ joints
#: the online form recomputes its running median every frame for the first UPDATE_ALWAYS usable frames,
#: then every UPDATE_EVERY frames (a median over the history costs more than the rest of a step)
UPDATE_ALWAYS, UPDATE_EVERY = 30, 10


@dataclass(frozen=True)
class FastConfig:
    """Settings of the fast refinement (chosen on the validation set, docs/prior.md).

    iters: Jacobi projection iterations; stiffness: the fraction of each bone's length error corrected per
    iteration (1 = the full move); confidence_power p: a joint's share of a bone's correction is
    proportional to its inverse confidence 1 / max(score, score_floor)^p (0: equal shares);
    symmetric: left/right bones share one length; smooth_s: temporal smoothing, seconds (0 = none, as
    for unrelated images; the Gaussian's sigma in the batch form, the exponential average's time constant
    online; frames must be in order); history: frames the online running median keeps;
    pose_components k: with a dog, each frame is first fitted by the first k components of the prior's
    training poses posed on that dog (`PoseBasis`; 0: no pose fit), regularised as a Gaussian with the
    joints' noise pose_noise_m (m), pose_iters rigid/linear alternations, then blended with the network
    (`sequence.blend_with_network`)."""
    iters: int = 10
    stiffness: float = 1.0
    confidence_power: float = 1.0
    score_floor: float = 0.05
    symmetric: bool = True
    smooth_s: float = 0.033      # 1 frame at 30 fps; no effect at 4 fps (chosen on 30 fps validation, docs/prior.md)
    history: int = 300
    pose_components: int = 20    # linear pose basis (0 = bone lengths only); needs the dog
    pose_noise_m: float = 0.045  # about the network's mean joint error (40 mm on validation): the regulariser
    pose_iters: int = 8

    def validate(self) -> "FastConfig":
        """One-line InputErrors for values the refinement cannot use; returns self."""
        if self.iters < 0 or not 0 < self.stiffness <= 1 or self.confidence_power < 0 or not self.score_floor > 0:
            raise InputError("fast refinement: need iters >= 0, 0 < stiffness <= 1, confidence_power >= 0 and "
                             "score_floor > 0 (e.g. FastConfig(iters=10, stiffness=1.0))")
        if self.smooth_s < 0 or self.history < 1:
            raise InputError("fast refinement: smooth_s must be >= 0 seconds and history >= 1 frame")
        if self.pose_components < 0 or not self.pose_noise_m > 0 or self.pose_iters < 1:
            raise InputError("fast refinement: need pose_components >= 0, pose_noise_m > 0 and pose_iters >= 1 "
                             "(e.g. FastConfig(pose_components=20, pose_noise_m=0.045))")
        return self


def robust_bone_lengths(joints: np.ndarray, symmetric: bool = True) -> np.ndarray:
    """Joints (F, 43, 3) m of one dog, usable frames only -> (42,) bone lengths, m: per bone the median
    over the frames; with `symmetric`, each left/right pair the mean of its two medians. NaN for a bone
    no frame measured."""
    lengths = bone_lengths(np.asarray(joints, np.float64))                 # (F, 42)
    if len(lengths) == 0:
        return np.full(NUM_JOINTS - 1, np.nan)
    return _symmetric(np.median(lengths, axis=0), symmetric)


def _symmetric(lengths: np.ndarray, symmetric: bool) -> np.ndarray:
    """(42,) -> each left/right pair given the mean of its two lengths (a midline bone is its own mirror)."""
    return 0.5 * (lengths + lengths[BONE_MIRROR]) if symmetric else lengths


def pose_weights(scores: np.ndarray, floor: float) -> np.ndarray:
    """(F, 43) scores -> (F, 43) weights of the pose fit: W1 (the paper's joint weights) x the score."""
    from ..body.skeleton import W1
    return W1 * np.maximum(np.nan_to_num(np.asarray(scores, np.float64), nan=floor), floor)


def shipped_pose_basis(dog, k: int, prior_file=None) -> PoseBasis:
    """`pose_basis` of a dog from the poses of the pose prior (prior_file; None: the shipped one)."""
    from ..shipped import prior_path
    return pose_basis(dog, _prior_rows(str(prior_file or prior_path())), k)


@lru_cache(maxsize=4)
def _prior_rows(path: str) -> np.ndarray:
    """The training pose rows (N, D) of a pose prior file, read once per process."""
    from ..prior.pose_prior import load_prior
    return load_prior(path).rows


def inverse_confidence(scores: np.ndarray, power: float, floor: float) -> np.ndarray:
    """(F, 43) scores -> (F, 43) relative mobility of each joint under the projection (1 / score^power)."""
    return np.maximum(np.nan_to_num(np.asarray(scores, np.float64), nan=floor), floor) ** -power


def project_bone_lengths(joints: np.ndarray, lengths: np.ndarray, mobility: np.ndarray, iters: int,
                         stiffness: float = 1.0, chunk: int = 1024) -> np.ndarray:
    """Joints (F, 43, 3) m, target bone lengths (42,) m (NaN: leave that bone), per-joint mobility (F, 43)
    (the share of a bone's correction a joint takes is its mobility over the two joints' sum) ->
    (F, 43, 3) joints whose bones are (after enough iterations) those lengths. Jacobi projection: every bone
    at once, each joint moved by the mean of its bones' corrections (order-free, so it vectorises); frames
    in chunks of `chunk` (the per-frame (43, 42) update matrices bound the memory)."""
    x = np.array(joints, np.float64)
    L = np.asarray(lengths, np.float64)
    keep = np.isfinite(L)
    L = np.where(keep, L, 0.0)
    gain = stiffness * keep                                                # (42,) 0 for bones left alone
    for lo in range(0, len(x), chunk):
        xs, m = x[lo:lo + chunk], mobility[lo:lo + chunk]
        share_c = m[:, BONE_CHILD] / np.maximum(m[:, BONE_PARENT] + m[:, BONE_CHILD], 1e-12)   # (f, 42)
        # per frame: joint moves (43, 3) = update (43, 42) @ bone errors (42, 3); the child moves back along
        # its bone by its share, the parent forward by the rest, each joint by the mean over its bones
        update = (_PARENT_OF * (1 - share_c)[:, None] - _CHILD_OF * share_c[:, None]) / _DEGREE[:, None]
        for _ in range(iters):
            d = _BONE_DIFF @ xs                                            # (f, 42, 3) child - parent
            n = np.sqrt((d * d).sum(-1, keepdims=True))
            xs += update @ (d * (gain[:, None] * (1.0 - L[:, None] / np.maximum(n, 1e-9))))
    return x


def smooth_sequence(joints: np.ndarray, scores: np.ndarray, sigma_frames: float) -> np.ndarray:
    """(F, 43, 3) joints of consecutive frames, (F, 43) scores -> (F, 43, 3): per joint the scores-weighted
    Gaussian mean over neighbouring frames (sigma in frames, window +-3 sigma, truncated at the ends)."""
    if sigma_frames <= 0 or len(joints) < 2:
        return np.array(joints, np.float64)
    r = int(np.ceil(3 * sigma_frames))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_frames) ** 2)
    w = np.maximum(np.nan_to_num(scores, nan=0.0), 1e-6)                  # (F, 43)
    F = len(joints)
    num, den = np.zeros_like(joints, dtype=np.float64), np.zeros(w.shape)
    for o, ko in zip(range(-r, r + 1), k):                                 # 2r + 1 shifted sums
        lo, hi = max(0, -o), min(F, F - o)
        if lo >= hi:
            continue
        num[lo:hi] += ko * w[lo + o:hi + o, :, None] * joints[lo + o:hi + o]
        den[lo:hi] += ko * w[lo + o:hi + o]
    return num / den[..., None]


@dataclass(frozen=True)
class PoseBasis:
    """A linear model of one dog's poses, body frame (the dog's neutral root rotation), metres:
    mean (43, 3) and components (k, 43, 3), each scaled by its standard deviation (unit-variance
    coefficients)."""
    mean: np.ndarray
    components: np.ndarray


def pose_basis(dog, rows: np.ndarray, k: int) -> PoseBasis:
    """A dog (`body.dog.Dog`: its skeleton) and pose-prior feature rows (N, D) (`PosePrior.rows`: the
    prior's training poses) -> the first k principal components of those poses' joints on that dog."""
    from ..body.kinematics import forward_kinematics
    from ..prior.features import features_to_pose
    q, t = features_to_pose(rows, np.broadcast_to(dog.neutral_quats, (len(rows), NUM_JOINTS, 4)),
                            np.zeros((len(rows), NUM_JOINTS, 3)))
    joints, _ = forward_kinematics(dog.offsets, q, np.zeros((len(rows), 3)), t)
    mean = joints.mean(0)
    x = (joints - mean).reshape(len(rows), -1)
    var, vec = np.linalg.eigh(x.T @ x / len(rows))                         # (129, 129): cheaper than the SVD of x
    top = np.argsort(var)[::-1][:k]
    return PoseBasis(mean, (vec[:, top].T * np.sqrt(np.maximum(var[top], 0.0))[:, None]).reshape(len(top), NUM_JOINTS, 3))


def _rigid(src: np.ndarray, dst: np.ndarray, w: np.ndarray):
    """Weighted best rotation + translation (F) of src (F, 43, 3) onto dst -> (R (F, 3, 3), src centre, dst centre)."""
    from ..body.rotations import best_rotation
    wn = (w / w.sum(1, keepdims=True))[..., None]
    cs, cd = (wn * src).sum(1, keepdims=True), (wn * dst).sum(1, keepdims=True)
    return best_rotation(np.swapaxes(src - cs, 1, 2) @ (wn * (dst - cd))), cs, cd


def fit_pose_basis(joints: np.ndarray, weights: np.ndarray, basis: PoseBasis, noise_m: float, iters: int = 4) -> np.ndarray:
    """Joints (F, 43, 3) camera m, weights (F, 43) -> (F, 43, 3): per frame the basis pose (coefficients c,
    unit Gaussian prior) and rigid motion minimising sum_j w_j |R (mean + B c)_j + T - joint_j|^2 + noise^2 |c|^2
    by alternating a weighted Kabsch and a linear solve for c. The weights act as precisions (not
    normalised), so a frame of unconfident joints leans more on the basis."""
    F, k = len(joints), len(basis.components)
    w = np.asarray(weights, np.float64)
    Bf = basis.components.reshape(k, -1)                                   # (k, 129)
    w3 = np.repeat(w, 3, axis=1)                                           # (F, 129) per coordinate
    A = (Bf[None] * w3[:, None]) @ Bf.T + noise_m ** 2 * np.eye(k)         # (F, k, k), fixed over the iterations
    pose = np.broadcast_to(basis.mean, joints.shape)
    for _ in range(iters):
        R, cs, cd = _rigid(pose, joints, w)
        body = (joints - cd) @ R + cs                                      # R^T (joint - cd) + cs: into the body frame
        b = (Bf[None] * w3[:, None]) @ (body - basis.mean).reshape(F, -1, 1)
        c = np.linalg.solve(A, b)[..., 0]                                  # (F, k)
        pose = basis.mean + np.tensordot(c, basis.components, 1)
    R, cs, cd = _rigid(pose, joints, w)
    return (pose - cs) @ np.swapaxes(R, 1, 2) + cd


def fast_refine(joints: np.ndarray, scores: np.ndarray, cfg: FastConfig = FastConfig(), fps: float | None = None,
                lengths: np.ndarray | None = None, dog=None, basis: PoseBasis | None = None) -> np.ndarray:
    """The batch form. Network joints (F, 43, 3) m of one dog, scores (F, 43), fps: the frames' rate when
    they are consecutive frames of a recording (cfg.smooth_s applies only then; None: unrelated images, no
    smoothing), lengths (42,) m to hold (None: the sequence's own, see the module doc), dog (`body.dog.Dog`,
    e.g. `sequence.choose_dog`'s; None: no pose fit) and its basis (None: built from the shipped prior's
    poses, about 20 ms) -> refined joints (F, 43, 3); NaN/collapsed frames unchanged."""
    joints = np.asarray(joints, np.float64)
    scores = np.asarray(scores, np.float64)
    cfg.validate()
    if joints.ndim != 3 or joints.shape[1:] != (NUM_JOINTS, 3) or scores.shape != joints.shape[:2]:
        raise InputError(f"fast_refine needs joints (F, 43, 3) and scores (F, 43), got {joints.shape} and {scores.shape}")
    if fps is not None and not fps > 0:
        raise InputError(f"fast_refine needs fps > 0 (or None for unrelated images), got {fps}")
    out = joints.copy()
    ok = ~bad_frames(joints) if len(joints) else np.zeros(0, bool)
    if not ok.any():
        return out
    x = joints[ok]
    if dog is not None and cfg.pose_components > 0:
        from .sequence import blend_with_network
        basis = basis or shipped_pose_basis(dog, cfg.pose_components)
        fit = fit_pose_basis(x, pose_weights(scores[ok], cfg.score_floor), basis, cfg.pose_noise_m, cfg.pose_iters)
        x = blend_with_network(fit, x, dog)                                # the network where the two agree
    if lengths is None:
        lengths = robust_bone_lengths(x, cfg.symmetric)
    if cfg.smooth_s > 0 and fps:     # smooth first: less noise to project (usable frames taken as consecutive)
        x = smooth_sequence(x, scores[ok], cfg.smooth_s * fps)
    out[ok] = project_bone_lengths(x, lengths, inverse_confidence(scores[ok], cfg.confidence_power, cfg.score_floor),
                                   cfg.iters, cfg.stiffness)
    return out


class FastRefiner:
    """The online (causal) form, frame at a time: `step(joints_cam (43, 3), scores (43,)) -> (43, 3)`.

    Bone lengths are the running median (left/right pairs averaged with cfg.symmetric) over the last
    cfg.history usable frames, this one included, recomputed every frame for the first UPDATE_ALWAYS
    frames and every UPDATE_EVERY frames after; with cfg.smooth_s and fps (the stream's frame rate),
    joints are first averaged exponentially over time (time constant smooth_s, scores-weighted,
    restarted after an unusable frame). With cfg.pose_components, each frame is first fitted by the dog's
    pose basis and blended with the network as in `fast_refine`: the dog given, or (without one) estimated
    from the running lengths once UPDATE_ALWAYS usable frames are in (shape_model: a ShapeModel or its
    path, None for the shipped one); the lengths stay the network's own. A frame with NaN or collapsed joints is returned unchanged and not counted."""

    def __init__(self, cfg: FastConfig = FastConfig(), fps: float | None = None, dog=None, shape_model=None):
        self.cfg = cfg.validate()
        if fps is not None and not fps > 0:
            raise InputError(f"FastRefiner needs fps > 0 (or None: no smoothing), got {fps}")
        self.alpha = 1.0 - np.exp(-1.0 / (cfg.smooth_s * fps)) if cfg.smooth_s > 0 and fps else 1.0
        self.bones = np.zeros((cfg.history, NUM_JOINTS - 1))   # ring buffer of the usable frames' bone lengths
        self.count = 0                                          # usable frames seen
        self.lengths = np.full(NUM_JOINTS - 1, np.nan)          # (42,) the current estimate, m
        self.mean = None                                        # exponential average: (43, 3) weighted sum, (43,) weights
        self.shape_model = shape_model                          # a ShapeModel or its path (None: the shipped one)
        self.dog, self.basis = dog, None
        if dog is not None and cfg.pose_components > 0:
            self.basis = shipped_pose_basis(dog, cfg.pose_components)

    def _estimate_dog(self):
        """After UPDATE_ALWAYS usable frames without a given dog: the shape model's dog with the running
        lengths (`shape.fit_part_lengths`) and its pose basis (tens of ms, once)."""
        from ..body.shape_model import ShapeModel
        from ..shipped import shape_model_path
        from .shape import fit_part_lengths
        model = self.shape_model
        if not isinstance(model, ShapeModel):
            model = ShapeModel.load(model or shape_model_path())
        self.dog = model.dog(fit_part_lengths(model, self.lengths), "estimated_dog")
        self.basis = shipped_pose_basis(self.dog, self.cfg.pose_components)

    def step(self, joints_cam: np.ndarray, scores: np.ndarray) -> np.ndarray:
        j = np.asarray(joints_cam, np.float64)
        s = np.asarray(scores, np.float64)
        if j.shape != (NUM_JOINTS, 3) or s.shape != (NUM_JOINTS,):
            raise InputError(f"FastRefiner.step needs joints (43, 3) and scores (43,), got {j.shape} and {s.shape}")
        if not np.isfinite(j).all() or np.linalg.norm(j - j.mean(0), axis=-1).max() < 0.02:   # fit.bad_frames' rule
            self.mean = None
            return j.copy()
        self.bones[self.count % self.cfg.history] = bone_lengths(j)
        self.count += 1
        if self.count <= UPDATE_ALWAYS or self.count % UPDATE_EVERY == 0:
            self.lengths = _symmetric(np.median(self.bones[:min(self.count, self.cfg.history)], axis=0), self.cfg.symmetric)
        if self.basis is None and self.cfg.pose_components > 0 and self.count >= UPDATE_ALWAYS:
            self._estimate_dog()
        if self.basis is not None:
            from .sequence import blend_with_network
            fit = fit_pose_basis(j[None], pose_weights(s[None], self.cfg.score_floor), self.basis,
                                 self.cfg.pose_noise_m, self.cfg.pose_iters)
            j = blend_with_network(fit, j[None], self.dog)[0]
        if self.alpha < 1.0:
            w = np.maximum(np.nan_to_num(s, nan=0.0), 1e-6)
            if self.mean is None:
                self.mean = (w[:, None] * j, w)
            else:
                a = self.alpha
                self.mean = ((1 - a) * self.mean[0] + a * w[:, None] * j, (1 - a) * self.mean[1] + a * w)
            j = self.mean[0] / self.mean[1][:, None]
        mobility = inverse_confidence(s[None], self.cfg.confidence_power, self.cfg.score_floor)
        return project_bone_lengths(j[None], self.lengths, mobility, self.cfg.iters, self.cfg.stiffness)[0]
