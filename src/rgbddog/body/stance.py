"""Neutral standing skeleton of a dog from its parameters, and its common pose.

The neutral stance is designed directly as joint positions (body frame: x left,
y up, z forward; metres; ground at y = 0; root above the origin). The common
pose, shared by all dogs as in the paper's shape model, gives every chain bone
a fixed direction (`CANONICAL_DIRS`); `common_pose` finds the bone offsets in
that pose and the local rotations that bend it into the dog's stance.
"""
from __future__ import annotations

import math

import numpy as np

from .params import DogParams, check_anatomy
from .rotations import align_vectors, matrix_to_quat
from .skeleton import JOINT_INDEX as J, NUM_JOINTS, PARENTS


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _dir(elev_deg: float, back: bool = False) -> np.ndarray:
    """Unit vector in the sagittal plane, `elev_deg` above horizontal, pointing forward (or back)."""
    e = math.radians(elev_deg)
    return np.array([0.0, math.sin(e), -math.cos(e) if back else math.cos(e)])


#: anatomy 2: the upper arm's share of the fore leg (scapula top to toe tip), Fischer & Lilje's 27 %
HUMERUS_FRACTION = 0.27
#: anatomy 2: femur / scapula (Sammett: "of approximately equal lengths") and tibia / forearm (Sammett: the
#: leg is longer than the forearm; docs/anatomy.md G6: 1.1-1.3), both near the short end: with the hip where
#: version 1 has it, longer bones bend the stifle under 100 degrees
FEMUR_OVER_SCAPULA = 0.92
TIBIA_OVER_FOREARM = 1.12


def _elbow_back_v2(y_scapula, y_arm, elbow_h, rest_len):
    """Anatomy 2 fore leg: how far the elbow, and the scapula top above it, lie behind the shoulder joint,
    metres. The humerus (shoulder joint at y_arm down to the elbow) is HUMERUS_FRACTION of the fore leg
    (scapula + humerus + rest_len: forearm, metacarpus, digits); the scapula's length grows with the
    return it lies back by, so this is a fixed point (a contraction: 30 steps reach 1e-12)."""
    hum_drop, scap_drop = y_arm - elbow_h, y_scapula - y_arm
    back = 0.0
    for _ in range(30):
        humerus = HUMERUS_FRACTION / (1.0 - HUMERUS_FRACTION) * (math.hypot(scap_drop, back) + rest_len)
        back = math.sqrt(max(humerus ** 2 - hum_drop ** 2, 0.0))
    return back


def _stifle(hip, hock, femur, tibia):
    """The stifle (y, z) in the sagittal plane: femur from the hip and tibia from the hock, in front of the
    hip-hock line (the intersection of the two circles; the femur stretched along the line if they miss)."""
    hip, hock = np.asarray(hip, float), np.asarray(hock, float)
    d_vec = hock - hip
    d = float(np.linalg.norm(d_vec))
    u = d_vec / d
    a = (femur ** 2 - tibia ** 2 + d ** 2) / (2 * d)
    h = math.sqrt(max(femur ** 2 - a ** 2, 0.0))
    normal = np.array([u[1], -u[0]])            # (y, z): perpendicular to the line, pointing forward
    if normal[1] < 0:
        normal = -normal
    return hip + a * u + h * normal


#: anatomy 2 hind leg in the standing dog (docs/anatomy.md, "G7" and "G8"): the stifle angle (femur to tibia)
#: the leg aims at, degrees, at rear_angulation 0 and 1 (linear); the metatarsus's lean from the vertical (the
#: hock behind the paw, "hock to heel perpendicular to the ground"); the femur's forward lean from the vertical
#: (G8: the stifle in front of the hip, under the front of the thigh, instead of under the hip with the tibia
#: running far back: the leg read as set back)
STIFLE_DEG = (135.0, 100.0)
METATARSUS_LEAN_DEG = 5.0
FEMUR_LEAN_DEG = 20.0


def _hind_leg_v2(hip, femur, tibia, paw_h, met_height, elbow_h, ang):
    """Anatomy 2 hind leg, standing: ((y, z) stifle, (y, z) hock, z of the metatarsophalangeal joint), metres.

    The femur leans FEMUR_LEAN_DEG forward from the vertical and the tibia turns back from it by the stifle's
    STIFLE_DEG angle; the metatarsus leans METATARSUS_LEAN_DEG from the vertical down to the paw. Where that
    puts the hock outside its heights (at least 0.5 x the default met_height, G6's hock height 35 % of the way
    from the carpus to the elbow; at most 0.85 x the elbow or the default) the hock is held at the bound and
    the stifle angle kept: the femur's lean gives way (the short-legged dogs, whose hocks cannot rise higher
    under their low elbows); where even the straight leg cannot reach, the hock rises to what it reaches."""
    y_hip, z_hip = hip
    theta = math.radians(STIFLE_DEG[0] + (STIFLE_DEG[1] - STIFLE_DEG[0]) * ang)
    alpha = math.radians(FEMUR_LEAN_DEG)
    beta = math.pi - theta - alpha                      # the tibia's lean back from the vertical
    y_st, z_st = y_hip - femur * math.cos(alpha), z_hip + femur * math.sin(alpha)
    y_hock, z_hock = y_st - tibia * math.cos(beta), z_st - tibia * math.sin(beta)
    lean = math.radians(METATARSUS_LEAN_DEG)
    y_lo = paw_h + 0.5 * (met_height - paw_h)
    y_hi = max(0.85 * elbow_h, met_height)
    if not y_lo <= y_hock <= y_hi:
        y_hock = min(max(y_hock, y_lo), y_hi)
        d = math.sqrt(femur ** 2 + tibia ** 2 - 2 * femur * tibia * math.cos(theta))   # hip to hock
        y_hock = max(y_hock, y_hip - 0.999 * (femur + tibia))                           # what the bones reach
        dy = y_hip - y_hock
        z_hock = z_hip - math.sqrt(max(d ** 2 - dy ** 2, 0.0))                          # behind the hip
        y_st, z_st = _stifle((y_hip, z_hip), (y_hock, z_hock), femur, tibia)
    z_foot = z_hock + (y_hock - paw_h) * math.tan(lean)
    return (y_st, z_st), (y_hock, z_hock), z_foot


def neutral_joints(p: DogParams, anatomy: int = 1, trunk_length: float | None = None) -> np.ndarray:
    """(43, 3) joint positions of the standing dog, metres, body frame.

    anatomy: 1 (the training data's dogs) or 2 (docs/anatomy.md: neck base in front of the withers,
    humerus 27 % of the fore leg with the elbow under the scapula top, femur = scapula, tibia 1.2 x
    forearm). trunk_length: the joint-to-joint trunk length L, metres, instead of body_length_ratio x H
    (anatomy 2's `make_dog` passes it so that the mesh's body length is the asked one).
    """
    v2 = check_anatomy(anatomy) == 2
    H = p.withers_height
    L = p.body_length_ratio * H if trunk_length is None else trunk_length   # point of shoulder .. point of buttock
    elbow_h = p.leg_length_ratio * H
    chest_depth = H - elbow_h
    chest_w = p.chest_width_ratio * H
    paw_len = p.paw_size_ratio * H
    paw_h = 0.35 * paw_len                      # pastern/fetlock joint above the ground
    ang = p.rear_angulation
    X = np.zeros((NUM_JOINTS, 3))

    def put(name, x, y, z):
        X[J[name]] = (x, y, z)

    # trunk: root over the pelvis, spine along the topline, a little below the withers
    z_buttock = -0.12 * L
    z_point_shoulder = z_buttock + L
    y_spine = H - 0.1 * chest_depth
    put("root", 0.0, y_spine - 0.02 * H, 0.0)
    put("spine01", 0.0, y_spine, 0.45 * z_point_shoulder)
    put("spine02", 0.0, y_spine, 0.82 * z_point_shoulder)

    for side, s in (("l", 1.0), ("r", -1.0)):
        # fore leg: scapula top -> point of shoulder -> elbow -> carpus -> fetlock -> toe tip
        y_arm = elbow_h + 0.45 * chest_depth
        scap_drop = H - 0.04 * H - y_arm
        y_carpus = max(0.28 * elbow_h, paw_h + 0.25 * paw_len)
        z_arm = z_point_shoulder - 0.05 * L
        if v2:
            rest = (math.hypot(elbow_h - y_carpus, 0.02 * H) + math.hypot(y_carpus - paw_h, 0.25 * (y_carpus - paw_h))
                    + math.hypot(paw_h - 0.12 * paw_len, 0.75 * paw_len))
            z_elbow = z_arm - _elbow_back_v2(H - 0.04 * H, y_arm, elbow_h, rest)
            z_scapula = z_elbow                  # elbow under the scapula top (pug, whippet standards)
        else:
            z_scapula = z_point_shoulder - 0.75 * scap_drop
            z_elbow = z_arm - (0.3 + 0.25 * ang) * (y_arm - elbow_h)
        put(f"{side}Shoulder", s * 0.28 * chest_w, H - 0.04 * H, z_scapula)
        put(f"{side}Arm", s * 0.42 * chest_w, y_arm, z_arm)
        put(f"{side}Forearm", s * 0.40 * chest_w, elbow_h, z_elbow)
        put(f"{side}Wrist", s * 0.36 * chest_w, y_carpus, z_elbow + 0.02 * H)
        put(f"{side}Hand", s * 0.36 * chest_w, paw_h, z_elbow + 0.02 * H + 0.25 * (y_carpus - paw_h))
        put(f"{side}Finger", s * 0.36 * chest_w, 0.12 * paw_len, z_elbow + 0.02 * H + 0.25 * (y_carpus - paw_h) + 0.75 * paw_len)

        # hind leg: hip -> stifle -> hock -> metatarsophalangeal joint -> toe tip
        hip_w = 0.8 * chest_w
        # anatomy 2: the hip joint 0.24 of the chest depth under the root (0.12 H on a chest of half the height,
        # as version 1 everywhere) and 0.4 of the chest depth's excess over H / 2 lower still: a deep-bodied,
        # short-legged dog's hip sits low in its deep hindquarters, so that its femur brings the stifle down to
        # the flank, where it shows, and the leg can bend at the asked angle over a low hock (G8; our tuning)
        y_hip = X[J["root"], 1] - (0.24 * chest_depth + 0.4 * max(chest_depth - 0.5 * H, 0.0) if v2 else 0.12 * H)
        z_hip = -0.06 * L
        put(f"{side}Leg", s * 0.38 * hip_w, y_hip, z_hip)
        if v2:
            # femur FEMUR_OVER_SCAPULA x the scapula, tibia TIBIA_OVER_FOREARM x the forearm, the leg bent so
            # that the dog stands with the stifle in front of the hip (`_hind_leg_v2`)
            femur = FEMUR_OVER_SCAPULA * float(np.linalg.norm(X[J[f"{side}Shoulder"]] - X[J[f"{side}Arm"]]))
            tibia = TIBIA_OVER_FOREARM * float(np.linalg.norm(X[J[f"{side}Forearm"]] - X[J[f"{side}Wrist"]]))
            (y_stifle, z_stifle), (y_hock, z_hock), z_foot = _hind_leg_v2(
                (y_hip, z_hip), femur, tibia, paw_h, y_carpus + 0.35 * (elbow_h - y_carpus), elbow_h, ang)
            put(f"{side}LowerLeg", s * 0.42 * hip_w, y_stifle, z_stifle)
            put(f"{side}Ankle", s * 0.36 * hip_w, y_hock, z_hock)
            put(f"{side}Foot", s * 0.36 * hip_w, paw_h, z_foot)
            put(f"{side}Toe", s * 0.36 * hip_w, 0.12 * paw_len, z_foot + 0.75 * paw_len)
            continue
        y_hock = 0.27 * H * (0.8 + 0.4 * p.leg_length_ratio)
        y_stifle, z_stifle = 0.5 * (y_hip + y_hock) + 0.05 * H, z_hip + (0.12 + 0.1 * ang) * H
        z_hock = z_hip - (0.08 + 0.14 * ang) * H
        put(f"{side}LowerLeg", s * 0.42 * hip_w, y_stifle, z_stifle)
        put(f"{side}Ankle", s * 0.36 * hip_w, y_hock, z_hock)
        put(f"{side}Foot", s * 0.36 * hip_w, paw_h, z_hock + (0.02 + 0.03 * (1 - ang)) * H)
        put(f"{side}Toe", s * 0.36 * hip_w, 0.12 * paw_len, X[J[f"{side}Foot"], 2] + 0.75 * paw_len)

    # neck: four vertebrae-like joints on a gentle curve, ending at the skull base
    neck_len = p.neck_length_ratio * H
    if v2:
        # the neck leaves the back just in front of the withers: its base a quarter of the neck's diameter
        # below the topline (mesh.py's trunk top), so the crest rises out of the back at the neck's angle
        y_top = y_spine + 0.1 * chest_depth - 0.02 * H
        base = np.array([0.0, y_top - 0.25 * p.neck_thickness_ratio * H, X[J["lShoulder"], 2] + 0.05 * H])
    else:
        base = X[J["spine02"]] + np.array([0.0, 0.06 * H, 0.06 * H])
    X[J["neck01"]] = base
    chain = ("neck01", "neck02", "neck03", "neck04", "head")
    for k in range(1, 5):
        elev = p.neck_angle_deg + 8.0 - 6.0 * k   # the neck flattens towards the head
        X[J[chain[k]]] = X[J[chain[k - 1]]] + 0.21 * neck_len * _dir(elev)

    # head: skull axis slopes down from the skull base to the nose
    skull = p.skull_length_ratio * H
    muzzle = p.muzzle_ratio * skull
    head_w = p.head_width_ratio * skull
    head = X[J["head"]]
    X[J["nose"]] = head + (skull + muzzle) * _dir(-15.0 + 0.15 * (p.neck_angle_deg - 45.0))
    for side, s in (("l", 1.0), ("r", -1.0)):
        ear_base = head + np.array([s * 0.5 * head_w, 0.45 * head_w, 0.2 * skull])  # on the cranium (mesh.py)
        X[J[f"{side}EarInner"]] = ear_base
        ear_len = p.ear_size_ratio * skull
        # pricked: up, a little out and back; hanging: down beside the cheek
        a = math.radians(-100.0 + 180.0 * p.ear_erect)   # elevation in the ear's plane
        ear_dir = _unit([s * (0.35 + 0.35 * math.cos(a) ** 2), math.sin(a), -0.15 + 0.25 * (1 - p.ear_erect)])
        X[J[f"{side}EarOuter"]] = ear_base + ear_len * ear_dir

    # tail: seven segments from the croup, root angle plus a curl towards the back
    tail_len = p.tail_length_ratio * H
    X[J["tailBase"]] = X[J["root"]] + np.array([0.0, 0.0, z_buttock + 0.02 * L])
    seg_lengths = tail_len * np.linspace(1.25, 0.75, 7) / 7.0
    elev = p.tail_carriage_deg
    prev = X[J["tailBase"]]
    for k, name in enumerate(("tail1", "tail2", "tail3", "tail4", "tail5", "tail6", "tailEnd")):
        if k > 0:
            # hanging tails droop further; curled tails bend up and over
            elev += 28.0 * p.tail_curl - 4.0 * (1.0 - p.tail_curl) * (elev > -75)
        X[J[name]] = prev + seg_lengths[k] * _dir(elev, back=True)
        prev = X[J[name]]
    return X


#: direction of each joint's bone (from its parent) in the common pose, for the
#: bones that define their parent's rotation; other offsets are free vectors.
CANONICAL_DIRS: dict[int, np.ndarray] = {}
MAIN_CHILD: dict[int, int] = {}


def _canon(child: str, d) -> None:
    c = J[child]
    CANONICAL_DIRS[c] = _unit(d)
    MAIN_CHILD[int(PARENTS[c])] = c


_canon("spine02", [0, 0, 1])
for _n in ("neck01", "neck02", "neck03", "neck04", "head"):
    _canon(_n, [0, 0.64, 0.77])
_canon("nose", [0, -0.34, 0.94])
for _s, _x in (("l", 1.0), ("r", -1.0)):
    _canon(f"{_s}Arm", [0, -0.8, 0.6])          # scapula
    _canon(f"{_s}Forearm", [0, -0.85, -0.5])    # humerus, elbow behind the shoulder
    _canon(f"{_s}Wrist", [0, -1, 0.03])
    _canon(f"{_s}Hand", [0, -0.97, 0.25])
    _canon(f"{_s}Finger", [0, -0.3, 0.95])
    _canon(f"{_s}LowerLeg", [0, -0.75, 0.65])   # femur, stifle in front of the hip
    _canon(f"{_s}Ankle", [0, -0.75, -0.65])     # tibia, hock behind the stifle
    _canon(f"{_s}Foot", [0, -1, 0.12])
    _canon(f"{_s}Toe", [0, -0.3, 0.95])
    _canon(f"{_s}EarOuter", [_x, 0.1, 0])  # sideways: halfway between pricked and hanging
for _n in ("tail1", "tail2", "tail3", "tail4", "tail5", "tail6", "tailEnd"):
    _canon(_n, [0, -0.34, -0.94])


def common_pose(joints_neutral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split a neutral stance into common-pose offsets and the rotations to the stance.

    joints_neutral (43, 3) -> (offsets (43, 3), neutral_quats (43, 4)) such that
    ``forward_kinematics(offsets, neutral_quats, joints_neutral[0])`` returns
    joints_neutral. Each joint's global rotation is the smallest one taking its
    main child's canonical bone direction onto the stance's; the root keeps
    identity (the stance is already in the body frame).
    """
    X = np.asarray(joints_neutral, dtype=np.float64)
    glob = np.zeros((NUM_JOINTS, 3, 3))
    local = np.zeros((NUM_JOINTS, 3, 3))
    offsets = np.zeros((NUM_JOINTS, 3))
    offsets[0] = X[0]
    for j in range(NUM_JOINTS):
        p = PARENTS[j]
        g_parent = np.eye(3) if p < 0 else glob[p]
        if j in MAIN_CHILD and j != 0:
            c = MAIN_CHILD[j]
            glob[j] = align_vectors(CANONICAL_DIRS[c], X[c] - X[j])
        else:
            glob[j] = g_parent
        local[j] = g_parent.T @ glob[j]
        if p >= 0:
            bone = X[j] - X[p]
            if j in CANONICAL_DIRS:
                offsets[j] = np.linalg.norm(bone) * CANONICAL_DIRS[j]
            else:
                offsets[j] = glob[p].T @ bone
    return offsets, matrix_to_quat(local)
