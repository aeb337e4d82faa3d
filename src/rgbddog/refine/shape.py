"""The shape of an unknown dog from predicted joints (paper Sec. 3.4, the supplementary's "Original" method).

Each bone's length is taken over the whole sequence (the median over usable frames, which ignores the
frames where the network misplaced a joint), the first 4 coefficients of the PCA shape model are fitted
to those lengths, and the model's neutral mesh and skeleton are held for the sequence.
Metres; joints in any frame (lengths do not depend on it).
"""
from __future__ import annotations

import numpy as np

from ..body.dog import Dog
from ..body.shape_model import ShapeModel
from ..body.skeleton import bone_lengths
from ..errors import InputError


def sequence_bone_lengths(joints: np.ndarray, usable: np.ndarray | None = None) -> np.ndarray:
    """(F, 43, 3) joints, (F,) usable frames -> (42,) median bone lengths (NaN for bones never measured)."""
    joints = np.asarray(joints, dtype=np.float64)
    if usable is not None:
        joints = joints[usable]
    if len(joints) == 0:
        raise InputError("no usable frame to measure the dog's bones from")
    return np.nanmedian(bone_lengths(joints), axis=0)


def estimate_dog(model: ShapeModel, joints: np.ndarray, usable: np.ndarray | None = None, k: int = 4,
                 name: str = "estimated_dog") -> tuple[Dog, np.ndarray]:
    """Predicted joints (F, 43, 3) -> (the shape model's dog with those bone lengths, its k coefficients)."""
    coeffs = model.fit_bone_lengths(sequence_bone_lengths(joints, usable), k=k)
    return model.dog(coeffs, name), coeffs
