"""Real dog motion capture as joint positions (the AI4Animation dog, 27 joints).

Format: one frame per line, 81 comma-separated floats (27 joints x, y, z),
metres, y up, the dog walking along +z at the start, x = its left: the same
axes as our body frame. 60 frames per second.

Source: Zhang, Starke, Komura, Saito, "Mode-Adaptive Neural Networks for
Quadruped Motion Control", SIGGRAPH 2018; CC BY-NC 4.0.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import butter, filtfilt

from ..body.dog import make_dog
from ..body.params import PARAM_SPECS, DogParams
from ..body.kinematics import offsets_from_joints, rest_joints
from ..body.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS
from ..body.stance import neutral_joints
from ..errors import InputError

MOCAP_FPS = 60.0
MOCAP_JOINTS = (
    "Hips", "HipsSite", "Spine", "Spine1", "Neck", "Head",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftHandSite",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightHandSite",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftFootSite",
    "RightUpLeg", "RightLeg", "RightFoot", "RightFootSite",
    "Tail", "Tail1", "Tail1Site",
)
MOCAP_PARENTS = (-1, 0, 1, 2, 3, 4, 3, 6, 7, 8, 9, 3, 11, 12, 13, 14, 0, 16, 17, 18, 0, 20, 21, 22, 0, 24, 25)

#: capture joint -> our joint. The capture's "Neck" sits at the skull base and
#: its "Head" at the end of the head (bone lengths 0.14 m and 0.17 m on a 0.40 m
#: dog: the neck, then skull and muzzle). Tail1 is halfway down the tail, where
#: our tail3 is (our tail segments are 1.25..0.75 of the mean length).
MOCAP_TO_OURS = {
    "Hips": "root", "Spine": "spine01", "Spine1": "spine02", "Neck": "head", "Head": "nose",
    "LeftShoulder": "lShoulder", "LeftArm": "lArm", "LeftForeArm": "lForearm", "LeftHand": "lWrist",
    "LeftHandSite": "lFinger",
    "RightShoulder": "rShoulder", "RightArm": "rArm", "RightForeArm": "rForearm", "RightHand": "rWrist",
    "RightHandSite": "rFinger",
    "LeftUpLeg": "lLeg", "LeftLeg": "lLowerLeg", "LeftFoot": "lAnkle", "LeftFootSite": "lToe",
    "RightUpLeg": "rLeg", "RightLeg": "rLowerLeg", "RightFoot": "rAnkle", "RightFootSite": "rToe",
    "Tail": "tailBase", "Tail1": "tail3", "Tail1Site": "tailEnd",
}
MAPPED_SOURCE = np.array([MOCAP_JOINTS.index(n) for n in MOCAP_TO_OURS])
MAPPED_OURS = np.array([JOINT_INDEX[n] for n in MOCAP_TO_OURS.values()])


class MocapError(InputError):
    """A motion-capture file that cannot be read."""


def load_joint_positions(path: str | Path) -> np.ndarray:
    """Read a 27-joint position file -> (F, 27, 3) metres; checks every line."""
    path = Path(path)
    if path.is_dir():
        raise MocapError(f"motion file '{path}' is a folder; give the joint-position text file")
    if not path.is_file():
        raise MocapError(f"motion file '{path}' not found")
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise MocapError(f"motion file '{path}' is not text; expected 81 comma-separated numbers per line") from None
    rows = []
    for k, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        fields = [f for f in line.split(",") if f.strip()]
        if len(fields) != 81:
            raise MocapError(f"{path}:{k}: {len(fields)} values, expected 81 (27 joints x 3); "
                             "is this an AI4Animation joint-position file?")
        try:
            vals = [float(f) for f in fields]
        except ValueError:
            raise MocapError(f"{path}:{k}: a value is not a number") from None
        if not all(math.isfinite(v) for v in vals):
            raise MocapError(f"{path}:{k}: NaN or infinite value; remove or fill the broken frames")
        rows.append(vals)
    if len(rows) < 2:
        raise MocapError(f"motion file '{path}' has {len(rows)} frame(s); need at least 2")
    positions = np.asarray(rows).reshape(-1, 27, 3)
    _check_capture(positions, path)
    return positions


def _check_capture(positions: np.ndarray, path) -> None:
    """A capture whose skeleton retargeting can use: every mapped bone of nonzero length (an all-zero or
    constant file has none) and a dog-sized skeleton in metres."""
    pairs = _segments()
    lengths = np.median([np.linalg.norm(positions[:, a] - positions[:, b], axis=1) for a, b in pairs], axis=1)
    short = [f"{MOCAP_JOINTS[a]}-{MOCAP_JOINTS[b]}" for (a, b), n in zip(pairs, lengths) if not n > 1e-3]
    if short:
        raise MocapError(f"motion file '{path}': joints coincide (bone(s) {', '.join(short[:3])} shorter than 1 mm; "
                         "an all-zero or constant file?); expected 27 joint positions (x, y, z) per line")
    size = float(np.median(np.ptp(positions, axis=1).max(axis=1)))
    if not 0.05 <= size <= 5.0:
        raise MocapError(f"motion file '{path}': the dog is {size:.3g} units across; positions must be metres "
                         "(convert centimetres or millimetres)")


def smooth_positions(positions: np.ndarray, fps: float = MOCAP_FPS, cutoff_hz: float = 8.0) -> np.ndarray:
    """Zero-phase low-pass (Butterworth, forward and backward: no lag) over time."""
    if len(positions) < 16:
        return positions.copy()
    b, a = butter(2, cutoff_hz / (0.5 * fps))
    return filtfilt(b, a, positions, axis=0, padlen=min(15, len(positions) - 1))


def _segments():
    """Rigid pairs of the capture skeleton that map onto pairs of our joints."""
    pairs = [(j, p) for j, p in enumerate(MOCAP_PARENTS) if p >= 0 and MOCAP_JOINTS[j] in MOCAP_TO_OURS
             and MOCAP_JOINTS[p] in MOCAP_TO_OURS]
    pairs.append((MOCAP_JOINTS.index("LeftUpLeg"), MOCAP_JOINTS.index("RightUpLeg")))
    pairs.append((MOCAP_JOINTS.index("LeftShoulder"), MOCAP_JOINTS.index("RightShoulder")))
    pairs.append((MOCAP_JOINTS.index("LeftArm"), MOCAP_JOINTS.index("RightArm")))
    return pairs


_FIT_PARAMS = ("withers_height", "body_length_ratio", "leg_length_ratio", "chest_width_ratio", "rear_angulation",
               "paw_size_ratio", "neck_length_ratio", "skull_length_ratio", "muzzle_ratio", "tail_length_ratio")


def fit_capture_dog(positions: np.ndarray, name: str = "captured_dog", start: DogParams | None = None) -> DogParams:
    """Dog parameters whose skeleton has the capture's segment lengths.

    The capture's bones are rigid; we match each to the straight distance
    between the two corresponding joints of our neutral stance (10 parameters,
    within their ranges, from a labrador-like start).
    """
    pairs = _segments()
    src = np.median([np.linalg.norm(positions[:, a] - positions[:, b], axis=1) for a, b in pairs], axis=1)
    ours = [(JOINT_INDEX[MOCAP_TO_OURS[MOCAP_JOINTS[a]]], JOINT_INDEX[MOCAP_TO_OURS[MOCAP_JOINTS[b]]]) for a, b in pairs]
    base = (start or DogParams(name)).to_dict()
    base["name"] = name
    x0 = np.array([base[n] for n in _FIT_PARAMS], dtype=float)
    lo = np.array([PARAM_SPECS[n][0] for n in _FIT_PARAMS])
    hi = np.array([PARAM_SPECS[n][1] for n in _FIT_PARAMS])

    def make(x):
        return DogParams(**{**base, **{n: float(v) for n, v in zip(_FIT_PARAMS, x)}})

    def residual(x):
        X = neutral_joints(make(x))
        d = np.array([np.linalg.norm(X[a] - X[b]) for a, b in ours])
        return (d - src) / src.mean()

    return make(np.round(least_squares(residual, np.clip(x0, lo, hi), bounds=(lo, hi)).x, 4)).validate()


def _chain_scales(positions: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Per joint, the factor that makes our bone chains as long as the capture's.

    Each capture bone maps onto a chain of our bones between two mapped
    joints (e.g. Hand -> HandSite onto wrist -> hand -> finger); all bones of a
    chain get the factor that matches its straight neutral length.
    """
    scale = np.ones(NUM_JOINTS)
    mapped = {JOINT_INDEX[o]: MOCAP_JOINTS.index(m) for m, o in MOCAP_TO_OURS.items()}
    for j_end, m_end in mapped.items():
        if j_end == 0:
            continue
        chain = [j_end]
        p = PARENTS[j_end]
        while p not in mapped:
            chain.append(p)
            p = PARENTS[p]
        m_start = mapped[p]
        src = np.median(np.linalg.norm(positions[:, m_end] - positions[:, m_start], axis=1))
        ours = np.linalg.norm(X[j_end] - X[p])
        scale[chain] = src / ours
    return scale


def _hip_cluster(positions: np.ndarray) -> np.ndarray:
    """The capture's rigid hip block (Spine, LeftUpLeg, RightUpLeg, Tail relative to Hips), (4, 3),
    in a body frame: x = left (hip to hip), z = forward (towards Spine), y = up."""
    names = ("Spine", "LeftUpLeg", "RightUpLeg", "Tail")
    rel = positions[:, [MOCAP_JOINTS.index(n) for n in names]] - positions[:, :1]
    fwd = rel[:, 0] / np.linalg.norm(rel[:, 0], axis=-1, keepdims=True)
    left = rel[:, 1] - rel[:, 2]
    x = left - (left * fwd).sum(-1, keepdims=True) * fwd
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    frame = np.stack([x, np.cross(fwd, x), fwd], -1)          # columns: x, y, z
    local = np.einsum("fji,fkj->fki", frame, rel)              # frame^T @ rel
    return np.median(local, axis=0)


def capture_dog(positions: np.ndarray, name: str = "captured_dog"):
    """A `Dog` with the captured dog's proportions.

    Fitted parameters give the flesh; then every chain of our bones between
    two mapped joints is scaled to the capture's segment length, the root's
    children (spine, hips, tail base) take the capture's rigid hip block, and
    the shoulder blades its shoulder width. So the skeleton can reach every
    captured joint; only the extra joints (neck, paws, tail) are ours.
    """
    params = fit_capture_dog(positions, name)
    X = neutral_joints(params)
    scale = _chain_scales(positions, X)
    X_new = X.copy()
    for j in range(1, len(X)):
        X_new[j] = X_new[PARENTS[j]] + scale[j] * (X[j] - X[PARENTS[j]])
    off = offsets_from_joints(X_new)
    off[[JOINT_INDEX[n] for n in ("spine01", "lLeg", "rLeg", "tailBase")]] = _hip_cluster(positions)
    width = np.median(np.linalg.norm(positions[:, MOCAP_JOINTS.index("LeftShoulder")]
                                     - positions[:, MOCAP_JOINTS.index("RightShoulder")], axis=1))
    for n, sign in (("lShoulder", 1.0), ("rShoulder", -1.0)):
        o = off[JOINT_INDEX[n]]
        length = np.linalg.norm(o)
        half = min(0.5 * width, 0.99 * length)
        yz = o[1:] / np.linalg.norm(o[1:]) * np.sqrt(length ** 2 - half ** 2)
        off[JOINT_INDEX[n]] = [sign * half, yz[0], yz[1]]
    return make_dog(params, joints=rest_joints(off))
