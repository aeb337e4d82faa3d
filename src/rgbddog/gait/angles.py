"""Joint angles of the legs: the angle at a joint between its two neighbouring joints, degrees (180 = straight)."""
from __future__ import annotations

import numpy as np

from ..body.skeleton import JOINT_INDEX as J

#: name -> (proximal joint, vertex joint, distal joint), per side ('{s}' is l or r).
ANGLES: dict[str, tuple[str, str, str]] = {
    "shoulder": ("{s}Shoulder", "{s}Arm", "{s}Forearm"),     # scapula top - shoulder joint - elbow
    "elbow": ("{s}Arm", "{s}Forearm", "{s}Wrist"),
    "carpus": ("{s}Forearm", "{s}Wrist", "{s}Hand"),
    "hip": ("spine01", "{s}Leg", "{s}LowerLeg"),              # back (stand-in for the pelvis) - hip - stifle
    "stifle": ("{s}Leg", "{s}LowerLeg", "{s}Ankle"),
    "hock": ("{s}LowerLeg", "{s}Ankle", "{s}Foot"),
}


def _angle(a, b, c):
    u, v = a - b, c - b
    cos = np.sum(u * v, -1) / np.maximum(np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def joint_angles(joints: np.ndarray) -> dict[str, np.ndarray]:
    """(F, 43, 3) joints (any frame: angles do not depend on it) -> {'l_shoulder': (F,) degrees, ...}."""
    out = {}
    for side in "lr":
        for name, (p, v, d) in ANGLES.items():
            a, b, c = (joints[:, J[n.format(s=side)]] for n in (p, v, d))
            out[f"{side}_{name}"] = _angle(a, b, c)
    return out
