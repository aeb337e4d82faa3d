"""The shape of an unknown dog from predicted joints (paper Sec. 3.4, the supplementary's "Original" method).

Each bone's length is taken over the whole sequence (the median over usable frames, which ignores the
frames where the network misplaced a joint), the first SHAPE_COEFFS (8) coefficients of the PCA shape model are fitted
to those lengths, and the model's neutral mesh and skeleton are held for the sequence.

Predicted single bones are noisy (median error about 30% of a bone on our test split, more for the
short tail segments), so the fit matches the summed length of each body part (tail, legs, neck and
head, spine) first and the single bones with a lower weight: this measured better than fitting the
bones alone (docs/prior.md). Metres; joints in any frame (lengths do not depend on it).
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from ..body.dog import Dog
from ..body.shape_model import ShapeModel
from ..body.skeleton import JOINT_NAMES, LEG_CHAINS, TRANSLATING_JOINTS, bone_lengths
from ..errors import InputError
from ..framestore import block_rows

#: shape coefficients fitted to the predicted bones (docs/prior.md)
SHAPE_COEFFS = 8

#: bones (indexed by their child joint - 1) summed per body part; the legs without the shoulder bones
PART_BONES = {
    "tail": [j - 1 for j, n in enumerate(JOINT_NAMES) if n.startswith("tail")],
    "legs": sorted(j - 1 for pair in LEG_CHAINS for chain in pair for j in chain if j not in TRANSLATING_JOINTS),
    "neck_head": [j - 1 for j, n in enumerate(JOINT_NAMES) if n.startswith("neck") or n in ("head", "nose")],
    "spine": [j - 1 for j, n in enumerate(JOINT_NAMES) if n.startswith("spine")],
}


def sequence_bone_lengths(joints: np.ndarray, usable: np.ndarray | None = None) -> np.ndarray:
    """(F, 43, 3) joints, (F,) usable frames -> (42,) median bone lengths (NaN for bones never measured)."""
    usable = np.ones(len(joints), bool) if usable is None else np.asarray(usable, bool)
    if not usable.any():
        raise InputError("no usable frame to measure the dog's bones from")
    # block by block: a stored (memory-mapped) sequence stays unresident; (F, 42) lengths are kept
    lengths = [bone_lengths(np.asarray(j, dtype=np.float64)[usable[s]]) for s, (j,) in block_rows(joints)]
    return np.nanmedian(np.concatenate(lengths), axis=0)


def estimate_dog(model: ShapeModel, joints: np.ndarray, usable: np.ndarray | None = None, k: int = SHAPE_COEFFS,
                 name: str = "estimated_dog") -> tuple[Dog, np.ndarray]:
    """Predicted joints (F, 43, 3) -> (the shape model's dog with those bone lengths, its k coefficients)."""
    coeffs = fit_part_lengths(model, sequence_bone_lengths(joints, usable), k=k)
    return model.dog(coeffs, name), coeffs


def fit_part_lengths(model: ShapeModel, bone_lengths: np.ndarray, k: int = SHAPE_COEFFS, bone_weight: float = 0.3,
                     prior: float = 0.01) -> np.ndarray:
    """First k shape coefficients matching (42,) bone lengths (NaN = unknown): relative errors of the
    part totals, plus bone_weight x the single bones' errors over the mean bone, plus a pull to the mean."""
    target = np.asarray(bone_lengths, dtype=np.float64)
    ok = np.isfinite(target) & (target > 1e-4)
    parts = [np.intersect1d(b, np.flatnonzero(ok)) for b in PART_BONES.values()]
    parts = [b for b in parts if len(b)]
    if ok.sum() < k:
        raise InputError(f"need at least {k} measured bones to estimate the dog's shape, got {int(ok.sum())}")
    norm = target[ok].mean()

    def residual(c):
        lengths = np.linalg.norm(model.offsets(c)[1:], axis=1)
        part = [(lengths[b].sum() - target[b].sum()) / target[b].sum() for b in parts]
        return np.concatenate([part, bone_weight * (lengths[ok] - target[ok]) / norm, np.sqrt(prior) * c])

    return least_squares(residual, np.zeros(k), method="lm").x
