"""BVH motions and bodies: a dog mesh on a file's own skeleton (`dog_for_motion`), and the dataset's
convention that a BVH's frame 0 is the neutral pose (`with_neutral_first`)."""
from __future__ import annotations

import numpy as np

from ..body.dog import Dog, make_dog
from ..body.params import DogParams
from ..body.motion import Motion
from ..body.rotations import matrix_to_quat, quat_to_matrix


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


def with_neutral_first(dog: Dog, motion: Motion) -> Motion:
    """The motion with the dog's neutral pose prepended as frame 0, the dataset's BVH convention."""
    return Motion(motion.offsets, np.concatenate([dog.neutral_quats[None], motion.quats]),
                  np.concatenate([dog.offsets[0][None], motion.root_pos]),
                  np.concatenate([np.zeros((1,) + motion.translations.shape[1:]), motion.translations]),
                  motion.frame_time)
