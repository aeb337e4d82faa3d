"""The paper's accuracy metrics (Sec. 4), batched over frames, by joint group.

3D metrics are in "head units": both skeletons are scaled by the factor that
makes the ground truth's head bone (head -> nose) 2 units long, as the paper's
tables (we scale the prediction by the ground truth's factor rather than by its
own head length, so a wrong predicted head does not rescale the whole error).

- MPJPE: mean joint distance after aligning the roots (translation only).
- PA-MPJPE: after a Procrustes alignment (rotation, translation and scale).
- PCK 3D / PA-PCK 3D: fraction of joints within 1 unit (half the head bone).
- PCK 2D: fraction of joints within 0.05 * sqrt(A) pixels, A = the dog's mask area
  in the full image (the paper's "alpha * A" read as a length).
- Paw-swing correlation (ours, issue 15; `paw_swing_correlation`): whether the predicted legs swing
  in time with the true ones, per leg, whatever the prediction's size or offset.

Inputs: joints (F, 43, 3) in metres (camera frame), pixels (F, 43, 2).
"""
from __future__ import annotations

import numpy as np

from ..body.rotations import best_rotation
from ..body.skeleton import BODY_JOINTS, HEAD_JOINTS, JOINT_INDEX, TAIL_JOINTS

GROUPS = {"All": tuple(range(43)), "Head": HEAD_JOINTS, "Body": BODY_JOINTS, "Tail": TAIL_JOINTS}
METRICS_3D = ("MPJPE", "PA-MPJPE", "PCK3D", "PA-PCK3D")
HEAD, NOSE = JOINT_INDEX["head"], JOINT_INDEX["nose"]


def head_scale(gt: np.ndarray) -> np.ndarray:
    """(F, J, 3) -> (F,) factor that makes each ground-truth head bone 2 units long."""
    return 2.0 / np.maximum(np.linalg.norm(gt[:, HEAD] - gt[:, NOSE], axis=-1), 1e-9)


def procrustes_align(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(F, J, 3) predictions moved onto gt by the best similarity transform per frame (Umeyama:
    the Kabsch rotation of the centred points, then the scale trace(R H) / |p|^2)."""
    mp, mg = pred.mean(1, keepdims=True), gt.mean(1, keepdims=True)
    p, g = pred - mp, gt - mg
    H = np.einsum("fji,fjk->fik", p, g)
    R = best_rotation(H)                                     # R p_j ~ g_j
    scale = np.einsum("fii->f", R @ H) / np.maximum((p ** 2).sum((1, 2)), 1e-12)
    return scale[:, None, None] * np.einsum("fik,fjk->fji", R, p) + mg


def joint_errors_3d(pred: np.ndarray, gt: np.ndarray) -> dict[str, np.ndarray]:
    """(F, J, 3) metres -> per-joint distances (F, J) in head units: root-aligned and Procrustes-aligned."""
    s = head_scale(gt)[:, None, None]
    p, g = pred * s, gt * s
    root = np.linalg.norm((p - p[:, :1]) - (g - g[:, :1]), axis=-1)
    pa = np.linalg.norm(procrustes_align(p, g) - g, axis=-1)
    return {"root": root, "pa": pa}


def metrics_3d(pred: np.ndarray, gt: np.ndarray) -> dict[str, dict[str, float]]:
    """metric -> group -> value, over all frames and the group's joints."""
    e = joint_errors_3d(pred, gt)
    out = {}
    for name, err, pck in (("MPJPE", e["root"], False), ("PA-MPJPE", e["pa"], False),
                           ("PCK3D", e["root"], True), ("PA-PCK3D", e["pa"], True)):
        out[name] = {g: float(((err[:, list(j)] <= 1.0) if pck else err[:, list(j)]).mean()) for g, j in GROUPS.items()}
    return out


def metrics_2d(pred_uv: np.ndarray, gt_uv: np.ndarray, mask_area: np.ndarray) -> dict[str, dict[str, float]]:
    """(F, J, 2) pixels, (F,) mask areas in pixels -> PCK2D and the mean pixel error, by group."""
    err = np.linalg.norm(pred_uv - gt_uv, axis=-1)
    thr = 0.05 * np.sqrt(np.asarray(mask_area, float))[:, None]
    return {"PCK2D": {g: float((err[:, list(j)] <= thr).mean()) for g, j in GROUPS.items()},
            "px": {g: float(err[:, list(j)].mean()) for g, j in GROUPS.items()}}


#: (top of the leg, paw) of each leg for the paw swing: left fore, right fore, left hind, right hind
SWING_LEGS = (("lArm", "lHand"), ("rArm", "rHand"), ("lLeg", "lFoot"), ("rLeg", "rFoot"))


def body_forward(joints: np.ndarray) -> np.ndarray:
    """(F, 43, 3) joints -> (F, 3) unit forward axes: from the hips' midpoint (lLeg, rLeg) to the points
    of the shoulders' (lArm, rArm), in the joints' own frame (e.g. the camera's; not made horizontal)."""
    J = JOINT_INDEX
    d = 0.5 * (joints[:, J["lArm"]] + joints[:, J["rArm"]]) - 0.5 * (joints[:, J["lLeg"]] + joints[:, J["rLeg"]])
    return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)


def turned_round(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(F, 43, 3) predicted and true joints (one frame for both, e.g. the camera's) -> (F,) bool: the
    predicted body faces more than 90 degrees away from the true one (`body_forward`, hips -> shoulders).

    A dog seen end-on and predicted facing the other way. PA-MPJPE does not see it: its alignment may turn
    the whole skeleton round (rotation about any axis), so a turned-round prediction is scored after being
    turned back; the root-aligned MPJPE (no rotation) counts it in full."""
    return np.einsum("fd,fd->f", body_forward(np.asarray(pred, dtype=np.float64)),
                     body_forward(np.asarray(gt, dtype=np.float64))) < 0.0


def paw_swing(joints: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """(F, 43, 3) joints, (F, 3) unit forward axes -> (F, 4) each leg's paw offset from the top of its
    leg (`SWING_LEGS`: lHand from lArm, ..., rFoot from rLeg) along the forward axis, in the joints' units:
    > 0 with the paw ahead of its shoulder or hip."""
    J = JOINT_INDEX
    off = np.stack([joints[:, J[paw]] - joints[:, J[top]] for top, paw in SWING_LEGS], 1)     # (F, 4, 3)
    return np.einsum("fld,fd->fl", off, forward)


def paw_swing_correlation(pred: np.ndarray, gt: np.ndarray, min_std: float = 0.01) -> np.ndarray:
    """(F, 43, 3) predicted and true joints of one sequence (metres, one frame for both, e.g. the
    camera's) -> (4,) per leg (`SWING_LEGS` order) the Pearson correlation over the frames between the
    true and the predicted paw swing: each paw's offset from the top of its own leg along the TRUE
    skeleton's forward axis of that frame (`body_forward(gt)`, used for both; `paw_swing`).

    1 = the predicted paw swings back and forth in time with the true one; it ignores the prediction's
    translation, a constant offset and the swing's amplitude (a stride too short or long). NaN where the
    true offset's standard deviation is below min_std metres (a still leg: nothing to follow) or a
    frame is not finite; 0 where the true leg swings and the predicted one does not move at all."""
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    forward = body_forward(gt)
    a, b = paw_swing(gt, forward), paw_swing(pred, forward)
    out = np.full(len(SWING_LEGS), np.nan)
    if len(gt) < 2 or not (np.isfinite(a).all() and np.isfinite(b).all()):
        return out
    a, b = a - a.mean(0), b - b.mean(0)
    sa, sb = a.std(0), b.std(0)
    for leg in range(len(SWING_LEGS)):
        if sa[leg] >= min_std:
            out[leg] = float((a[:, leg] * b[:, leg]).mean() / (sa[leg] * sb[leg])) if sb[leg] > 1e-12 else 0.0
    return out


def format_table(rows: list[tuple[str, str, dict[str, dict[str, float]]]]) -> str:
    """Paper layout: one block per (dog, method), one line per metric, columns All Head Body Tail.
    rows: (dog, method, metric -> group -> value)."""
    head = f"{'dog':16s} {'method':22s} {'metric':9s}" + "".join(f"{g:>8s}" for g in GROUPS)
    lines = [head, "-" * len(head)]
    for dog, method, table in rows:
        for k, (metric, by_group) in enumerate(table.items()):
            lead = f"{dog:16s} {method:22s}" if k == 0 else " " * 39
            lines.append(f"{lead} {metric:9s}" + "".join(f"{by_group[g]:8.3f}" for g in GROUPS))
    return "\n".join(lines)
