"""BVH motion files for the 43-joint dog skeleton.

Conventions, as in the RGBD-Dog dataset: frame 0 is the dog's neutral pose;
axes are Maya-style (y up), the same as our body frame; rotation channels are
intrinsic Euler angles in degrees in the order the file gives, per joint.

Our choices, stated because BVH leaves them open:
- units are metres (`scale` converts files written in cm: scale=0.01);
- position channels *replace* a joint's OFFSET: they are its full local
  translation (OFFSET + our translation), as Blender's and most importers read
  them; a joint without position channels sits at its OFFSET. The root has
  OFFSET 0 and its channels are its absolute position;
- the shoulders and ear bases carry position channels (their translations);
- (files rgbddog wrote before issue 17 *added* the channels to the OFFSET;
  read with this reader, their shoulders and ear bases sit an OFFSET too far);
- every one of the 43 joints is a JOINT (end joints such as the nose get an
  ``End Site`` with a zero offset), so all 43 names are in the file.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..body.motion import Motion
from ..body.rotations import euler_to_matrix, matrix_to_euler, matrix_to_quat, quat_to_matrix
from ..errors import InputError
from ..files import atomic_write_lines
from ..framestore import release
from ..body.skeleton import JOINT_INDEX, JOINT_NAMES, NUM_JOINTS, PARENTS, TRANSLATING_JOINTS


class BvhError(InputError):
    """A BVH file that cannot be read as a dog skeleton."""


_CHANNEL_NAMES = {f"{a}{k}" for a in "XYZ" for k in ("position", "rotation")}
_MIN_FRAME_TIME, _MAX_FRAME_TIME = 1e-4, 10.0      # seconds per frame: 10 kHz .. one frame per 10 s
_MAX_VALUE = 1e6                                  # |channel value| (file units, degrees): beyond is corruption


@dataclass(frozen=True)
class BvhJoint:
    name: str
    parent: int
    offset: np.ndarray          # (3,)
    channels: tuple[str, ...]   # e.g. ("Xposition", ..., "Zrotation", "Xrotation", "Yrotation")


# ---------------------------------------------------------------- reading

def parse_bvh(text: str, scale: float = 1.0) -> tuple[list[BvhJoint], np.ndarray, float]:
    """Parse BVH text in its own hierarchy -> (joints, motion (F, C) channel values, frame time)."""
    tokens = text.split()
    joints: list[BvhJoint] = []
    stack: list[int] = []
    i = 0
    n = len(tokens)

    def expect(word):
        nonlocal i
        if i >= n or tokens[i] != word:
            raise BvhError(f"BVH: expected '{word}' near token {i} ('{tokens[i] if i < n else 'end of file'}')")
        i += 1

    if not tokens or tokens[0] != "HIERARCHY":
        raise BvhError("not a BVH file: it must start with HIERARCHY")
    i = 1
    pending = None          # (name, parent) of the joint whose block is open
    try:
        while i < n and tokens[i] != "MOTION":
            tok = tokens[i]
            if tok in ("ROOT", "JOINT"):
                pending = (tokens[i + 1], stack[-1] if stack else -1)
                i += 2
            elif tok == "End":
                expect("End"), expect("Site"), expect("{")
                expect("OFFSET")
                i += 3
                expect("}")
            elif tok == "{":
                i += 1
                name, parent = pending
                expect("OFFSET")
                off = np.array([float(t) for t in tokens[i:i + 3]])
                if len(off) != 3 or not (np.isfinite(off).all() and np.abs(off).max() < _MAX_VALUE):
                    raise BvhError(f"joint '{name}' has a bad OFFSET {' '.join(tokens[i:i + 3])} (expected 3 finite numbers)")
                off = off * scale
                i += 3
                channels: tuple[str, ...] = ()
                if tokens[i] == "CHANNELS":
                    k = int(tokens[i + 1])
                    channels = tuple(tokens[i + 2:i + 2 + k])
                    if not 0 <= k <= 6 or len(channels) != k or not all(c in _CHANNEL_NAMES for c in channels):
                        raise BvhError(f"joint '{name}': 'CHANNELS {tokens[i + 1]}' must be followed by that many "
                                       f"(at most 6) of Xposition ... Zrotation, got {' '.join(channels[:6])}")
                    i += 2 + k
                joints.append(BvhJoint(name, parent, off, channels))
                stack.append(len(joints) - 1)
            elif tok == "}":
                stack.pop()
                i += 1
            else:
                raise BvhError(f"BVH: unexpected token '{tok}' in HIERARCHY")
        expect("MOTION")
        expect("Frames:")
        frames = int(tokens[i]); i += 1
        expect("Frame"), expect("Time:")
        frame_time = float(tokens[i]); i += 1
        values = np.array(tokens[i:], dtype=np.float64)
    except (IndexError, ValueError) as e:
        if isinstance(e, BvhError):
            raise
        raise BvhError(f"BVH: malformed file ({e})") from None
    if stack:
        raise BvhError("BVH: unbalanced braces in HIERARCHY")
    n_ch = sum(len(j.channels) for j in joints)
    if frames < 1:
        raise BvhError(f"BVH: 'Frames: {frames}': a motion needs at least 1 frame (frame 0: the neutral pose)")
    if values.size != frames * n_ch:
        raise BvhError(f"BVH: MOTION has {values.size} values, expected {frames} frames x {n_ch} channels "
                       "(the file is truncated, or 'Frames:' or a CHANNELS line is wrong)")
    if not (math.isfinite(frame_time) and _MIN_FRAME_TIME <= frame_time <= _MAX_FRAME_TIME):
        raise BvhError(f"BVH: 'Frame Time: {frame_time}' is absurd; it is seconds per frame, between "
                       f"{_MIN_FRAME_TIME} and {_MAX_FRAME_TIME:g} (0.0333333 for 30 fps)")
    values = values.reshape(frames, n_ch)
    bad = ~np.isfinite(values) | (np.abs(values) >= _MAX_VALUE)
    if bad.any():
        f, c = np.argwhere(bad)[0]
        raise BvhError(f"BVH: MOTION frame {f} channel {c} is {values[f, c]} (NaN, inf or above {_MAX_VALUE:g}): "
                       "the file is corrupt; re-export it")
    return joints, values, frame_time


def _local_transforms(joints: list[BvhJoint], values: np.ndarray, scale: float):
    """Per joint: local rotation (F, 3, 3) and local translation (F, 3) from channels: a joint's position
    channels replace its OFFSET."""
    F = len(values)
    rots, trans = [], []
    col = 0
    for jt in joints:
        t = np.broadcast_to(jt.offset, (F, 3)).copy()
        if any(ch[1:].lower() == "position" for ch in jt.channels):
            t[:] = 0.0                    # channels give the full local translation
        order, angles = "", []
        for ch in jt.channels:
            axis, kind = ch[0].upper(), ch[1:].lower()
            if kind == "position":
                t[:, "XYZ".index(axis)] += values[:, col] * scale
            elif kind == "rotation":
                order += axis
                angles.append(values[:, col])
            else:
                raise BvhError(f"BVH: unknown channel '{ch}' on joint '{jt.name}'")
            col += 1
        if order:
            if len(order) != 3 or set(order) != set("XYZ"):
                raise BvhError(f"BVH: joint '{jt.name}' must have 3 rotation channels (has {order})")
            R = euler_to_matrix(np.stack(angles, -1), order)
        else:
            R = np.broadcast_to(np.eye(3), (F, 3, 3))
        rots.append(R)
        trans.append(t)
    return rots, trans


def read_bvh(path: str | os.PathLike, scale: float = 1.0) -> Motion:
    """Read a dog BVH whose joints carry the dataset's 43 names (any offsets: any dog).

    Joints are matched by name; every one of the 43 must be present with the
    dataset's parent. Extra joints are not allowed (they would change FK).
    Position channels are a joint's full local translation; our translation = that - OFFSET.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise BvhError(f"BVH '{path}' is not a text file, so not a BVH; give a .bvh motion file") from None
    except OSError as e:
        raise BvhError(f"cannot read BVH file '{path}': {e.strerror or e}; check the path") from None
    try:
        joints, values, frame_time = parse_bvh(text, scale)
    except BvhError as e:
        raise BvhError(f"BVH '{path}': {str(e).removeprefix('BVH: ')}") from None
    names = [j.name for j in joints]
    missing = [n for n in JOINT_NAMES if n not in names]
    extra = [n for n in names if n not in JOINT_INDEX]
    twice = sorted({n for n in names if names.count(n) > 1})
    if missing or extra or twice:
        raise BvhError(f"BVH '{path}' is not the 43-joint dog skeleton: missing {missing[:5]}, extra {extra[:5]}"
                       f"{f', twice {twice[:5]}' if twice else ''}; write one with 'rgbddog motion generate' or "
                       "'rgbddog motion import'")
    for jt in joints:
        want = PARENTS[JOINT_INDEX[jt.name]]
        got = -1 if jt.parent < 0 else JOINT_INDEX[joints[jt.parent].name]
        if want != got:
            raise BvhError(f"BVH '{path}': joint '{jt.name}' has parent "
                           f"'{joints[jt.parent].name if jt.parent >= 0 else None}', expected '{JOINT_NAMES[want] if want >= 0 else None}'")
    try:
        rots, trans = _local_transforms(joints, values, scale)
    except BvhError as e:
        raise BvhError(f"BVH '{path}': {str(e).removeprefix('BVH: ')}") from None
    F = len(values)
    offsets = np.zeros((NUM_JOINTS, 3))
    R = np.zeros((F, NUM_JOINTS, 3, 3))
    T = np.zeros((F, NUM_JOINTS, 3))
    for k, jt in enumerate(joints):
        j = JOINT_INDEX[jt.name]
        offsets[j] = jt.offset
        R[:, j] = rots[k]
        T[:, j] = trans[k] - jt.offset
    root_pos = T[:, 0] + offsets[0]
    offsets[0] = root_pos[0]  # the neutral (first) frame's root position stands for the rest root
    translations = T.copy()
    translations[:, 0] = 0.0
    return Motion(offsets, matrix_to_quat(R), root_pos, translations, frame_time)


# ---------------------------------------------------------------- writing

def _fmt(v, digits: int = 8) -> str:
    # 8 decimals of a metre / 7 of a degree keep write-then-read within 1e-7 m
    return " ".join(f"{x:.{digits}f}" for x in v)


def bvh_text(motion: Motion, rotation_order: str = "ZXY") -> str:
    """BVH text for a motion of our skeleton (see the module doc for conventions)."""
    return "".join(bvh_lines(motion, rotation_order))


def bvh_lines(motion: Motion, rotation_order: str = "ZXY"):
    """`bvh_text` as lines (each with its newline), the motion's generated frame by frame."""
    children = {j: [c for c in range(NUM_JOINTS) if PARENTS[c] == j] for j in range(NUM_JOINTS)}
    rot_ch = " ".join(f"{a}rotation" for a in rotation_order)
    pos_ch = "Xposition Yposition Zposition"
    lines = ["HIERARCHY"]

    def write(j, depth):
        pad = "\t" * depth
        kind = "ROOT" if j == 0 else "JOINT"
        lines.append(f"{pad}{kind} {JOINT_NAMES[j]}")
        lines.append(pad + "{")
        off = np.zeros(3) if j == 0 else motion.offsets[j]
        lines.append(f"{pad}\tOFFSET {_fmt(off)}")
        if j == 0 or j in TRANSLATING_JOINTS:
            lines.append(f"{pad}\tCHANNELS 6 {pos_ch} {rot_ch}")
        else:
            lines.append(f"{pad}\tCHANNELS 3 {rot_ch}")
        for c in children[j]:
            write(c, depth + 1)
        if not children[j]:
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t" + "{", f"{pad}\t\tOFFSET 0.000000 0.000000 0.000000", f"{pad}\t" + "}"])
        lines.append(pad + "}")

    write(0, 0)
    order = []

    def walk(j):
        order.append(j)
        for c in children[j]:
            walk(c)
    walk(0)
    lines += ["MOTION", f"Frames: {motion.num_frames}", f"Frame Time: {motion.frame_time:.8f}"]
    yield from (line + "\n" for line in lines)
    for start in range(0, motion.num_frames, 256):           # the Euler angles a block of frames at a time
        euler = matrix_to_euler(quat_to_matrix(motion.quats[start:start + 256]), rotation_order)   # (B, 43, 3)
        for b in range(len(euler)):
            f = start + b
            row = []
            for j in order:
                if j == 0:
                    row.append(_fmt(motion.root_pos[f]))
                elif j in TRANSLATING_JOINTS:      # the full local translation: OFFSET + ours
                    row.append(_fmt(motion.offsets[j] + motion.translations[f, j]))
                row.append(_fmt(euler[b, j], 7))
            yield " ".join(row) + "\n"
        release(motion.quats, motion.root_pos, motion.translations)    # stored (memory-mapped) motions


def write_bvh(path: str | os.PathLike, motion: Motion, rotation_order: str = "ZXY") -> None:
    atomic_write_lines(path, bvh_lines(motion, rotation_order))


def neutral_motion(dog) -> Motion:
    """One frame: the dog's neutral stance on its common-pose offsets."""
    F = 1
    return Motion(dog.offsets.copy(), dog.neutral_quats[None].copy(), dog.offsets[0][None].copy(),
                  np.zeros((F, NUM_JOINTS, 3)), 1.0 / 59.94)
