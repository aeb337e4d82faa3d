"""A motion of our 43-joint skeleton: the type every stage passes around (BVH files, generated
actions, retargeted capture, the refinement's fit).

World frame y up, metres; rotations are local unit quaternions (w, x, y, z), joints in the
dataset's order (`body.skeleton`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import forward_kinematics


@dataclass(frozen=True)
class Motion:
    """offsets (43, 3), quats (F, 43, 4) local rotations, root_pos (F, 3),
    translations (F, 43, 3) (shoulders, ear bases), frame_time in seconds."""
    offsets: np.ndarray
    quats: np.ndarray
    root_pos: np.ndarray
    translations: np.ndarray
    frame_time: float

    @property
    def num_frames(self) -> int:
        return len(self.quats)

    def joints(self) -> np.ndarray:
        """(F, 43, 3) world joint positions, metres."""
        return forward_kinematics(self.offsets, self.quats, self.root_pos, self.translations)[0]
