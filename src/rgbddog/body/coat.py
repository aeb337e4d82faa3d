"""A coat: the dog's surface pushed out along its normals by fur of several scales (issue 15, item 2).

    dog = coated(make_dog(params), length_m=0.02, rng=np.random.default_rng(0))

The capsule-union mesh is smooth where real dogs are not: fur stands off the body by millimetres (a
smooth coat) to several centimetres (a long coat), longer on the neck's ruff, the chest and the tail,
short on the lower legs and the face, and in tufts and waves. `coated` displaces the common-pose mesh
(`Dog.vertices_common`) along its vertex normals by `length_m` times a per-region gain (`REGION_GAIN`,
by the vertex's skinning weights) times a seeded field of random waves at three scales (`coat_field`).
Skeleton, weights and faces are unchanged, so a coated dog keeps the template's topology and poses
exactly as before: the coat is a rendering variant for training data, not a shape-model parameter
(the PCA shape model is fitted to bodies without it). Units: metres, body frame (x left, y up, z forward).

`brushed` adds a brush: the long, full fur of a fox's, a German shepherd's or a collie's tail, thin at
the root, full along the middle, tapering to the tip (`BRUSH_PROFILE`), so the tail seen from behind is
a broad shape hanging over the hind legs and not a thin stick. Same topology and joints.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .mesh import vertex_normals
from .skeleton import JOINT_NAMES

#: fur length relative to the coat's, where a bone's skinning weight is (a joint's name starting with the key)
REGION_GAIN = {"tail": 1.8, "lEar": 0.5, "rEar": 0.5, "neck": 1.5, "spine02": 1.3, "lShoulder": 1.2,
               "rShoulder": 1.2, "head": 0.3, "nose": 0.2, "lForearm": 0.5, "rForearm": 0.5, "lWrist": 0.3,
               "rWrist": 0.3, "lHand": 0.3, "rHand": 0.3, "lFinger": 0.3, "rFinger": 0.3, "lLowerLeg": 0.6,
               "rLowerLeg": 0.6, "lAnkle": 0.3, "rAnkle": 0.3, "lFoot": 0.3, "rFoot": 0.3, "lToe": 0.3,
               "rToe": 0.3}
#: wavelengths (m) of the coat's waves: the lie of the coat, tufts, strands
COAT_SCALES_M = (0.15, 0.06, 0.025)
#: a brush's fur along the tail, root to tip (tailBase, tail1 .. tail6, tailEnd), relative to its length
BRUSH_PROFILE = {"tailBase": 0.25, "tail1": 0.6, "tail2": 0.9, "tail3": 1.0, "tail4": 1.0, "tail5": 0.9,
                 "tail6": 0.7, "tailEnd": 0.4}


def joint_gain() -> np.ndarray:
    """(43,) each joint's bone's fur gain (REGION_GAIN by name prefix, else 1)."""
    return np.array([next((g for k, g in REGION_GAIN.items() if n.startswith(k)), 1.0) for n in JOINT_NAMES])


def coat_field(points: np.ndarray, rng: np.random.Generator, waves: int = 6) -> np.ndarray:
    """(V, 3) points (m) -> (V,) in [0, 1]: the sum over COAT_SCALES_M of `waves` plane waves each (random
    directions and phases; finer scales weigh less), rescaled to [0, 1]."""
    total = np.zeros(len(points))
    for level, wavelength in enumerate(COAT_SCALES_M):
        dirs = rng.normal(size=(waves, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        phase = rng.uniform(0, 2 * np.pi, waves)
        total += 0.6 ** level * np.sin(2 * np.pi * points @ dirs.T / wavelength + phase).sum(1)
    lo, hi = total.min(), total.max()
    return (total - lo) / (hi - lo) if hi > lo else np.zeros_like(total)


def coated(dog, length_m: float, rng: np.random.Generator):
    """The Dog with a coat `length_m` long (m; ~0.005 smooth, ~0.02 medium, ~0.05 long): its common-pose
    mesh displaced outward by length_m x region gain x (0.3 + 0.7 x coat_field), the rest unchanged."""
    if length_m <= 0:
        return dog
    v = dog.vertices_common
    gain = np.asarray(dog.weights) @ joint_gain()
    push = length_m * gain * (0.3 + 0.7 * coat_field(v, rng))
    return replace(dog, vertices_common=v + push[:, None] * vertex_normals(v, dog.faces))


def brushed(dog, length_m: float, rng: np.random.Generator):
    """The Dog with a brush of a tail: the tail's vertices (by skinning weight) pushed out along their
    normals by length_m (m; a fox's ~0.04-0.06 at 0.4 m withers) x `BRUSH_PROFILE` x (0.7 + 0.3 x
    `coat_field`), the rest unchanged. Apply after `coated` (the normals are the coat's)."""
    if length_m <= 0:
        return dog
    v = dog.vertices_common
    profile = np.array([BRUSH_PROFILE.get(n, 0.0) for n in JOINT_NAMES])
    push = length_m * (np.asarray(dog.weights) @ profile) * (0.7 + 0.3 * coat_field(v, rng))
    return replace(dog, vertices_common=v + push[:, None] * vertex_normals(v, dog.faces))
