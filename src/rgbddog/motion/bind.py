"""Give a BVH motion a body: a dog mesh on the file's own skeleton."""
from __future__ import annotations

import numpy as np

from ..body.dog import Dog, make_dog
from ..body.params import DogParams
from ..body.rotations import matrix_to_quat, quat_to_matrix
from ..io.bvh import Motion


def dog_for_motion(motion: Motion, params: DogParams) -> tuple[Dog, Motion]:
    """A dog whose skeleton is the motion's frame 0 (the neutral pose, as the dataset's
    BVHs), with `params` shaping only the flesh; and the motion re-expressed on it
    (same joint positions: each rotation kept as a change from frame 0)."""
    neutral = motion.joints()[0]
    dog = make_dog(params, joints=neutral)
    R = quat_to_matrix(motion.quats)
    delta = np.swapaxes(quat_to_matrix(motion.quats[0])[None], -1, -2) @ R
    quats = matrix_to_quat(quat_to_matrix(dog.neutral_quats)[None] @ delta)
    quats[:, 0] = motion.quats[:, 0]
    return dog, Motion(dog.offsets, quats, motion.root_pos, motion.translations, motion.frame_time)
