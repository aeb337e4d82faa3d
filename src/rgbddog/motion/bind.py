"""BVH motions and bodies: a dog mesh on a file's own skeleton (`dog_for_motion`), and the dataset's
convention that a BVH's frame 0 is the neutral pose (`with_neutral_first`)."""
from __future__ import annotations

import numpy as np

from ..body.dog import Dog, make_dog
from ..body.kinematics import forward_kinematics
from ..body.params import DogParams
from ..body.motion import Motion
from ..body.rotations import matrix_to_quat, quat_to_matrix
from ..body.stance import CANONICAL_DIRS, common_pose, neutral_joints

#: frame 0 is taken as a neutral pose when its local rotations differ from the stance rotations of its
#: own joints by less than this (degrees, every joint but the root); see `frame0_is_neutral`
NEUTRAL_TOL_DEG = 0.1
#: the file's OFFSETs follow rgbddog's common pose when each bone is this parallel to its canonical direction
_CANONICAL_COS = np.cos(np.radians(1.0))


def _angle_deg(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    return np.degrees(2 * np.arccos(np.clip(np.abs((qa * qb).sum(-1)), 0.0, 1.0)))


def offsets_are_common_pose(offsets: np.ndarray) -> bool:
    """Whether a file's OFFSETs are rgbddog's common pose (each bone along its canonical direction), as
    every BVH rgbddog writes (generated, imported, predicted): then the dog's stance rotations apply to them."""
    for j, d in CANONICAL_DIRS.items():
        n = np.linalg.norm(offsets[j])
        if n > 1e-9 and offsets[j] @ d < _CANONICAL_COS * n:
            return False
    return True


def frame0_is_neutral(motion: Motion) -> bool:
    """The rule: frame 0 is a neutral pose (the dataset's convention) unless the OFFSETs are rgbddog's common
    pose and frame 0's local rotations are not the stance of its own joints. A neutral frame written by rgbddog
    (`with_neutral_first`: the dog's `neutral_quats`) is exactly the smallest rotation taking each canonical bone
    onto its stance bone, so `common_pose` of its joints (root rotation dropped) gives its rotations back (to
    ~1e-4 degrees after the file's rounding); a posed frame (IK walk, capture, a prediction's first frame)
    carries twists and bends that it does not (degrees). Files in another convention keep frame 0."""
    if not offsets_are_common_pose(motion.offsets):
        return True
    q = motion.quats[0].copy()
    q[0] = [1.0, 0.0, 0.0, 0.0]
    X = forward_kinematics(motion.offsets, q[None], motion.root_pos[:1], motion.translations[:1])[0][0]
    _, stance = common_pose(X)
    return float(_angle_deg(stance[1:], q[1:]).max()) < NEUTRAL_TOL_DEG


def rest_for_motion(motion: Motion, params: DogParams) -> tuple[np.ndarray, np.ndarray]:
    """(rest joints (43, 3), their local rotations (43, 4)): frame 0 when it is neutral (`frame0_is_neutral`),
    else the file's OFFSETs posed by the stance rotations `params` design (root upright, facing +z)."""
    if frame0_is_neutral(motion):
        return motion.joints()[0], motion.quats[0]
    _, quats = common_pose(neutral_joints(params.validate()))
    root = np.array([0.0, motion.offsets[0][1], 0.0])
    return forward_kinematics(motion.offsets, quats[None], root[None])[0][0], quats


def dog_for_motion(motion: Motion, params: DogParams, rest: str = "frame0") -> tuple[Dog, Motion]:
    """A dog whose skeleton is the motion's rest pose (frame 0; with rest="auto", `rest_for_motion`: frame 0 when
    it is the neutral pose, as the dataset's BVHs, else the file's OFFSETs in the stance `params` design, e.g. a
    predicted skeleton.bvh),
    with `params` shaping only the flesh; and the motion re-expressed on it (same joint positions: each
    rotation kept as a change from the rest pose).
    rest: "frame0" takes frame 0 as the rest pose, the BVH contract of `rgbddog render` (and what the
    bundled sample and the shipped model's test figures were rendered with); "auto" applies
    `rest_for_motion` (`motion view`, which also draws predicted BVHs whose frame 0 is posed)."""
    if rest not in ("frame0", "auto"):
        raise ValueError(f"rest must be 'frame0' or 'auto', not {rest!r}")
    if rest == "frame0":
        rest_joints, rest_quats = motion.joints()[0], motion.quats[0]
    else:
        rest_joints, rest_quats = rest_for_motion(motion, params)
    dog = make_dog(params, joints=rest_joints)
    R = quat_to_matrix(motion.quats)
    delta = np.swapaxes(quat_to_matrix(rest_quats)[None], -1, -2) @ R
    quats = matrix_to_quat(quat_to_matrix(dog.neutral_quats)[None] @ delta)
    quats[:, 0] = motion.quats[:, 0]
    return dog, Motion(dog.offsets, quats, motion.root_pos, motion.translations, motion.frame_time)


def with_neutral_first(dog: Dog, motion: Motion) -> Motion:
    """The motion with the dog's neutral pose prepended as frame 0, the dataset's BVH convention."""
    return Motion(motion.offsets, np.concatenate([dog.neutral_quats[None], motion.quats]),
                  np.concatenate([dog.offsets[0][None], motion.root_pos]),
                  np.concatenate([np.zeros((1,) + motion.translations.shape[1:]), motion.translations]),
                  motion.frame_time)
