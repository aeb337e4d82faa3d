"""The 43-joint anatomical dog skeleton of RGBD-Dog, in the dataset's joint order.

Body frame used everywhere in `rgbddog.body` (metres, radians): x = the dog's
left, y = up, z = forward (the direction the dog faces in its neutral stance).
It is right handed (x = y cross z), y-up like the dataset's Maya-style BVH.

Joint j's local rotation turns the bones from j to its children, as in BVH:
``G_j = G_parent(j) @ T(offset_j + translation_j) @ R_j``.

Degrees of freedom (DOF)
------------------------
The paper counts 95 DOF, 83 without the ears; it does not list them per joint,
so this table is our choice, written to follow canine anatomy (hinges at the
elbow and stifle, swing-only tail and toe joints) and to total 95 / 83:

=====================  ========================  =====
joints                 per joint                 total
=====================  ========================  =====
root                   3 rotation + 3 position       6
spine01, spine02       3 rotation                    6
l/rShoulder            3 rotation + 3 translation   12
l/rArm                 3 rotation                    6
l/rForearm (elbow)     1 (flexion, about x)          2
l/rWrist (carpus)      2 (flexion x, abduction z)    4
l/rHand (pastern)      1 (flexion)                   2
neck01..neck04         3 rotation                   12
head                   3 rotation                    3
l/rLeg (hip)           3 rotation                    6
l/rLowerLeg (stifle)   1 (flexion)                   2
l/rAnkle (hock)        2 (flexion x, twist y)        4
l/rFoot (paw)          1 (flexion)                   2
tailBase, tail1        3 rotation                    6
tail2..tail6           2 (pitch x, yaw y)           10
end sites              0 (finger, nose, toes,        0
                       tailEnd, ear tips)
-- sum without ears --                              83
l/rEarInner            3 rotation + 3 translation   12
=====================  ========================  =====
                                                    95
"""
from __future__ import annotations

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "root", "spine01", "spine02",
    "lShoulder", "lArm", "lForearm", "lWrist", "lHand", "lFinger",
    "rShoulder", "rArm", "rForearm", "rWrist", "rHand", "rFinger",
    "neck01", "neck02", "neck03", "neck04", "head", "nose",
    "lEarInner", "lEarOuter", "rEarInner", "rEarOuter",
    "lLeg", "lLowerLeg", "lAnkle", "lFoot", "lToe",
    "rLeg", "rLowerLeg", "rAnkle", "rFoot", "rToe",
    "tailBase", "tail1", "tail2", "tail3", "tail4", "tail5", "tail6", "tailEnd",
)
NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}

_PARENT_NAMES = {
    "root": None, "spine01": "root", "spine02": "spine01",
    "lShoulder": "spine02", "lArm": "lShoulder", "lForearm": "lArm",
    "lWrist": "lForearm", "lHand": "lWrist", "lFinger": "lHand",
    "rShoulder": "spine02", "rArm": "rShoulder", "rForearm": "rArm",
    "rWrist": "rForearm", "rHand": "rWrist", "rFinger": "rHand",
    "neck01": "spine02", "neck02": "neck01", "neck03": "neck02", "neck04": "neck03",
    "head": "neck04", "nose": "head",
    "lEarInner": "head", "lEarOuter": "lEarInner", "rEarInner": "head", "rEarOuter": "rEarInner",
    "lLeg": "root", "lLowerLeg": "lLeg", "lAnkle": "lLowerLeg", "lFoot": "lAnkle", "lToe": "lFoot",
    "rLeg": "root", "rLowerLeg": "rLeg", "rAnkle": "rLowerLeg", "rFoot": "rAnkle", "rToe": "rFoot",
    "tailBase": "root", "tail1": "tailBase", "tail2": "tail1", "tail3": "tail2",
    "tail4": "tail3", "tail5": "tail4", "tail6": "tail5", "tailEnd": "tail6",
}
#: parent index of each joint, -1 for the root; parents always precede children.
PARENTS: np.ndarray = np.array(
    [-1 if _PARENT_NAMES[n] is None else JOINT_INDEX[_PARENT_NAMES[n]] for n in JOINT_NAMES],
    dtype=np.int64,
)
assert all(PARENTS[j] < j for j in range(NUM_JOINTS))

#: index of each joint's mirror image across the sagittal plane (itself when on the midline).
MIRROR: np.ndarray = np.array(
    [JOINT_INDEX.get(("r" + n[1:]) if n.startswith("l") and n[1].isupper() else
                     ("l" + n[1:]) if n.startswith("r") and n[1].isupper() else n, i)
     for i, n in enumerate(JOINT_NAMES)],
    dtype=np.int64,
)
#: (left, right) joint index pairs.
SYMMETRIC_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (i, int(MIRROR[i])) for i, n in enumerate(JOINT_NAMES) if MIRROR[i] != i and n.startswith("l")
)

#: evaluation groups of the paper's tables.
HEAD_JOINTS = tuple(JOINT_INDEX[n] for n in (
    "neck01", "neck02", "neck03", "neck04", "head", "nose",
    "lEarInner", "lEarOuter", "rEarInner", "rEarOuter"))
TAIL_JOINTS = tuple(range(JOINT_INDEX["tailBase"], NUM_JOINTS))
BODY_JOINTS = tuple(j for j in range(NUM_JOINTS) if j not in HEAD_JOINTS and j not in TAIL_JOINTS)
GROUPS: dict[str, tuple[int, ...]] = {
    "All": tuple(range(NUM_JOINTS)), "Head": HEAD_JOINTS, "Body": BODY_JOINTS, "Tail": TAIL_JOINTS,
}

#: per-joint fitting weights W1 (supplementary "Joint-specific Weights").
W1: np.ndarray = np.array(
    [5, 5, 5, 0.8, 0.5, 0.8, 1, 1, 1, 0.8, 0.5, 0.8, 1, 1, 1,
     0.8, 0.5, 0.5, 0.8, 1, 1, 0.1, 0, 0.1, 0, 0.8, 1, 1, 1, 1, 0.8, 1, 1, 1, 1,
     1, 1, 1, 1, 1, 1, 1, 1], dtype=np.float64)

#: the legs as (left chain, right chain), proximal to distal: front (shoulder to finger), hind (hip to toe).
LEG_CHAINS: tuple[tuple[list[int], list[int]], ...] = tuple(
    tuple([JOINT_INDEX[side + n] for n in names] for side in "lr")
    for names in (("Shoulder", "Arm", "Forearm", "Wrist", "Hand", "Finger"), ("Leg", "LowerLeg", "Ankle", "Foot", "Toe")))

#: joints that carry a translation as well as a rotation (shoulders, ear bases).
TRANSLATING_JOINTS = tuple(JOINT_INDEX[n] for n in ("lShoulder", "rShoulder", "lEarInner", "rEarInner"))
EAR_JOINTS = tuple(JOINT_INDEX[n] for n in ("lEarInner", "lEarOuter", "rEarInner", "rEarOuter"))

def unsided(name: str) -> str:
    """A joint's name without its side: 'lArm' -> 'Arm', 'rEarInner' -> 'EarInner', 'neck01' -> 'neck01'."""
    return name[1:] if name[0] in "lr" and name[1].isupper() else name


#: rotation axes each joint may use (body-frame axes at the neutral pose, see module doc).
ROTATION_AXES: dict[str, str] = {}
for _n in JOINT_NAMES:
    _b = unsided(_n)
    ROTATION_AXES[_n] = {
        "Forearm": "x", "Wrist": "xz", "Hand": "x", "LowerLeg": "x", "Ankle": "xy", "Foot": "x",
        "Finger": "", "Toe": "", "nose": "", "tailEnd": "", "EarOuter": "",
        "tail2": "xy", "tail3": "xy", "tail4": "xy", "tail5": "xy", "tail6": "xy",
    }.get(_b, "xyz")


def dof_table() -> dict[str, int]:
    """Degrees of freedom per joint name (rotation axes + 3 for each translation)."""
    table = {}
    for j, n in enumerate(JOINT_NAMES):
        dof = len(ROTATION_AXES[n])
        if j == 0 or j in TRANSLATING_JOINTS:
            dof += 3
        table[n] = dof
    return table


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """Length of the bone from each joint's parent to it.

    joints: (..., 43, 3) positions in metres. Returns (..., 42) for joints 1..42.
    """
    joints = np.asarray(joints)
    return np.linalg.norm(joints[..., 1:, :] - joints[..., PARENTS[1:], :], axis=-1)


# Anatomical range of each joint's rotation away from the dog's neutral stance,
# degrees, per allowed axis (body-frame axes: x = left, so +x pitches a
# forward-pointing bone down and a down-pointing bone backward). Signs follow
# flexion: the elbow and hock flex with -x, the carpus and stifle with +x.
# Generous, for plausibility checks and IK penalties, not a veterinary table.
_LIMITS_DEG = {
    "root": (180, 180, 180), "spine01": (25, 20, 20), "spine02": (25, 20, 20),
    "Shoulder": (45, 15, 15), "Arm": (80, 30, 30), "Forearm": ((-110, 20), 0, 0),
    "Wrist": ((-15, 120), 0, 15), "Hand": (40, 0, 0), "Finger": (0, 0, 0),
    "neck01": (35, 35, 25), "neck02": (35, 35, 25), "neck03": (35, 35, 25), "neck04": (35, 35, 25),
    "head": (50, 45, 30), "nose": (0, 0, 0), "EarInner": (60, 60, 60), "EarOuter": (0, 0, 0),
    "Leg": ((-120, 70), 30, 30), "LowerLeg": ((-20, 140), 0, 0), "Ankle": ((-140, 30), 15, 0),
    "Foot": (45, 0, 0), "Toe": (0, 0, 0),
    "tailBase": (70, 70, 30), "tail1": (50, 50, 20), "tail2": (45, 45, 0), "tail3": (45, 45, 0),
    "tail4": (45, 45, 0), "tail5": (45, 45, 0), "tail6": (45, 45, 0), "tailEnd": (0, 0, 0),
}


def rotation_limits() -> np.ndarray:
    """(43, 3, 2) lower/upper bounds, radians, of each joint's rotation vector
    (relative to the neutral stance) about the body axes x, y, z; (0, 0) where
    the joint has no such degree of freedom (see ROTATION_AXES)."""
    out = np.zeros((NUM_JOINTS, 3, 2))
    for j, n in enumerate(JOINT_NAMES):
        key = unsided(n)
        for a, lim in enumerate(_LIMITS_DEG[key]):
            if "xyz"[a] not in ROTATION_AXES[n]:
                continue
            lo, hi = lim if isinstance(lim, tuple) else (-lim, lim)
            if n.startswith("r") and n[1].isupper() and a > 0:
                lo, hi = -hi, -lo          # mirror the y and z ranges for the right side
            out[j, a] = np.radians([lo, hi])
    return out
