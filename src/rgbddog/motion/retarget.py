"""Motion capture -> motion of our 43-joint skeleton, for any dog.

1. Solve IK on the captured dog itself (`mocap.capture_dog`: its own segment
   lengths), targets = the capture's joints (smoothed without lag).
2. For another dog, carry the solved motion over as changes from the neutral
   stance (the same bends on the new dog's own bones), scale the root's path
   by the ratio of hip heights (stride scales with leg length), then solve IK
   again on the new dog with its feet pinned where they stand during each
   contact and not below the ground: no foot skating, no floor penetration.

Units: metres; world frame y up, x = the dog's left at the start, z forward.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.dog import Dog
from ..body.kinematics import forward_kinematics
from ..body.rotations import matrix_to_quat, matrix_to_rotvec, quat_to_matrix
from ..body.skeleton import GROUPS, JOINT_INDEX, NUM_JOINTS
from ..body.motion import Motion
from .ik import IKResult, solve_ik_windows
from .mocap import MAPPED_OURS, MAPPED_SOURCE, MOCAP_FPS, capture_dog, smooth_positions

TOES = tuple(JOINT_INDEX[n] for n in ("lFinger", "rFinger", "lToe", "rToe"))
PAWS = tuple(JOINT_INDEX[n] for n in ("lHand", "rHand", "lFoot", "rFoot"))


def body_frame(joints: np.ndarray) -> np.ndarray:
    """(F, 43, 3) joints -> (F, 3, 3) rotation whose columns are the body's x (left), y (up), z (forward),
    from the hips (lLeg - rLeg) and the back (root -> spine02)."""
    fwd = joints[:, JOINT_INDEX["spine02"]] - joints[:, 0]
    left = joints[:, JOINT_INDEX["lLeg"]] - joints[:, JOINT_INDEX["rLeg"]]
    z = fwd / np.linalg.norm(fwd, axis=-1, keepdims=True)
    x = left - (left * z).sum(-1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], -1)


def contacts(toes: np.ndarray, fps: float, height: float = 0.03, speed: float = 0.25) -> np.ndarray:
    """(F, K, 3) toe positions -> (F, K) bool: the foot is planted (low and nearly still)."""
    v = np.zeros(toes.shape[:2])
    v[1:] = np.linalg.norm(np.diff(toes[..., [0, 2]], axis=0), axis=-1) * fps
    v[0] = v[1] if len(v) > 1 else 0.0
    return (toes[..., 1] < height) & (v < speed)


def foot_skating(toes: np.ndarray, planted: np.ndarray) -> float:
    """Mean horizontal toe slide (mm) per frame over frames where the foot stays planted."""
    both = planted[1:] & planted[:-1]
    if not both.any():
        return 0.0
    slide = np.linalg.norm(np.diff(toes[..., [0, 2]], axis=0), axis=-1)
    return float(1e3 * slide[both].mean())


@dataclass(frozen=True)
class RetargetReport:
    """Errors on the mapped joints (mm, mean and max, overall and per group) and foot quality."""
    mean_mm: float
    max_mm: float
    group_mean_mm: dict
    bone_angle_deg: float        # mean angle between the result's and the capture's mapped bones
    skating_mm: float            # per planted frame, over the toe joints
    penetration_mm: float        # deepest joint below the ground
    frames: int

    def summary(self) -> str:
        """Two lines for people: foot quality and error per group, then the mapped joints' error (last)."""
        g = self.group_mean_mm
        return (f"foot skating {self.skating_mm:.2f} mm/frame, floor penetration {self.penetration_mm:.1f} mm; "
                f"per group Head {g['Head']:.1f}, Body {g['Body']:.1f}, Tail {g['Tail']:.1f} mm\n"
                f"retargeting error over mapped joints: mean {self.mean_mm:.1f} mm, max {self.max_mm:.1f} mm")


def _bone_angles(joints, targets) -> float:
    """Mean angle (degrees) between corresponding mapped bones: proportion-free."""
    from .mocap import MOCAP_JOINTS, MOCAP_PARENTS, MOCAP_TO_OURS
    cols = {MOCAP_JOINTS.index(m): k for k, m in enumerate(MOCAP_TO_OURS)}
    cols[1] = cols[0]                                         # HipsSite is at Hips
    pairs = [(cols[j], cols[p]) for j, p in enumerate(MOCAP_PARENTS) if j in cols and j > 1 and p in cols]
    ours = joints[:, MAPPED_OURS]
    a = np.stack([ours[:, c] - ours[:, p] for c, p in pairs], 1)
    b = np.stack([targets[:, c] - targets[:, p] for c, p in pairs], 1)
    cos = (a * b).sum(-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())


def _report(joints, targets, fps) -> RetargetReport:
    err = 1e3 * np.linalg.norm(joints[:, MAPPED_OURS] - targets, axis=-1)   # (F, M)
    groups = {}
    for g in ("Head", "Body", "Tail"):
        cols = [k for k, j in enumerate(MAPPED_OURS) if j in GROUPS[g]]
        groups[g] = float(err[:, cols].mean())
    toes = joints[:, list(TOES)]
    return RetargetReport(float(err.mean()), float(err.max()), groups, _bone_angles(joints, targets),
                          foot_skating(toes, contacts(toes, fps)), float(max(0.0, -1e3 * joints[..., 1].min())),
                          len(joints))


def solve_on_capture(positions: np.ndarray, dog: Dog, fps: float = MOCAP_FPS, progress=None) -> tuple[IKResult, np.ndarray]:
    """IK of `dog` (with the capture's proportions) onto the capture's mapped joints."""
    smooth = smooth_positions(positions, fps)
    F = len(smooth)
    targets = np.zeros((F, NUM_JOINTS, 3))
    targets[:, MAPPED_OURS] = smooth[:, MAPPED_SOURCE]
    w = np.zeros(NUM_JOINTS)
    w[MAPPED_OURS] = 1.0
    # initial root rotation: the capture's body frame against the dog's neutral one
    neutral = dog.neutral_joints[None]
    R0 = body_frame(targets) @ np.swapaxes(body_frame(neutral), -1, -2)
    root0 = targets[:, 0]
    result = solve_ik_windows(dog.offsets, dog.neutral_quats, targets, w, init_root_rotvec=matrix_to_rotvec(R0),
                              init_root_pos=root0, floor=True, progress=progress)
    return result, smooth[:, MAPPED_SOURCE]


def transfer(result: IKResult, source: Dog, target: Dog, fps: float = MOCAP_FPS, progress=None) -> IKResult:
    """Carry a motion solved on `source` over to `target` (see module doc)."""
    F = len(result.quats)
    ratio = _hip_height(target) / _hip_height(source)
    # same change from the stance on the target's own stance
    R_src = quat_to_matrix(result.quats)
    N_src = quat_to_matrix(source.neutral_quats)[None]
    N_tgt = quat_to_matrix(target.neutral_quats)[None]
    delta = np.swapaxes(N_src, -1, -2) @ R_src
    R_tgt = N_tgt @ delta
    R_tgt[:, 0] = R_src[:, 0]
    root = result.root_pos.copy()
    ground0 = np.array([root[0, 0], 0.0, root[0, 2]])
    root = ground0 + (root - ground0) * ratio          # path and bounce scale with the legs
    root[:, 1] += target.offsets[0, 1] - source.offsets[0, 1] * ratio
    trans = result.translations * ratio
    joints, _ = forward_kinematics(target.offsets, matrix_to_quat(R_tgt), root, trans)

    # pin the feet: where the source planted a foot, hold the target's toe still on the ground
    src_toes = result.joints[:, list(TOES)]
    planted = contacts(src_toes, fps)
    toes = joints[:, list(TOES)].copy()
    for k in range(len(TOES)):
        f = 0
        while f < F:
            if planted[f, k]:
                g = f
                while g + 1 < F and planted[g + 1, k]:
                    g += 1
                toes[f:g + 1, k] = toes[f:g + 1, k].mean(0) * [1, 0, 1]   # one spot on the floor
                f = g + 1
            else:
                f += 1
    toes[..., 1] = np.maximum(toes[..., 1], 0.0)
    targets = joints.copy()
    targets[:, list(TOES)] = toes
    w = np.ones((F, NUM_JOINTS))
    w[:, list(TOES)] = np.where(planted, 20.0, 1.0)
    Rroot = quat_to_matrix(result.quats[:, 0]) @ np.swapaxes(quat_to_matrix(target.neutral_quats[0])[None], -1, -2)
    init = np.zeros((F, NUM_JOINTS, 3))
    init[:, 1:] = matrix_to_rotvec(delta[:, 1:].reshape(-1, 3, 3)).reshape(F, NUM_JOINTS - 1, 3)
    return solve_ik_windows(target.offsets, target.neutral_quats, targets, w, init_root_rotvec=matrix_to_rotvec(Rroot),
                            init_root_pos=root, init_omega=init, floor=True,
                            progress=progress)


def _hip_height(dog: Dog) -> float:
    return float(dog.neutral_joints[[JOINT_INDEX["lLeg"], JOINT_INDEX["rLeg"]], 1].mean())


@dataclass(frozen=True)
class CaptureSolution:
    """A capture solved on the captured dog: the dog, the IK result, the smoothed mapped joints (F, 26, 3)."""
    source: Dog
    result: IKResult
    mapped: np.ndarray
    fps: float


def solve_capture(positions: np.ndarray, fps: float = MOCAP_FPS, progress=None) -> CaptureSolution:
    """Build the captured dog and solve the capture on it (the expensive half of retargeting)."""
    source = capture_dog(positions)
    result, mapped = solve_on_capture(positions, source, fps, progress)
    return CaptureSolution(source, result, mapped, fps)


def retarget_solution(sol: CaptureSolution, target: Dog | None = None, progress=None):
    """(Motion of `target` (default: the captured dog), RetargetReport, the dog) from a solved capture.

    The report's errors compare the result's mapped joints with the capture
    (for another dog: with the capture scaled by the ratio of hip heights,
    about the start point on the ground), so at the captured dog's own size
    they are the IK's accuracy.
    """
    if target is None:
        target, final, ref = sol.source, sol.result, sol.mapped
    else:
        final = transfer(sol.result, sol.source, target, sol.fps, progress)
        ratio = _hip_height(target) / _hip_height(sol.source)
        ground0 = np.array([sol.mapped[0, 0, 0], 0.0, sol.mapped[0, 0, 2]])
        ref = ground0 + (sol.mapped - ground0) * ratio
    motion = Motion(target.offsets, final.quats, final.root_pos, final.translations, 1.0 / sol.fps)
    return motion, _report(final.joints, ref, sol.fps), target


def retarget_capture(positions: np.ndarray, target: Dog | None = None, fps: float = MOCAP_FPS, progress=None):
    """27-joint capture -> (Motion of `target` (default: the captured dog itself), RetargetReport, the dog)."""
    return retarget_solution(solve_capture(positions, fps, progress), target, progress)
