"""An animated, skinned dog as binary glTF 2.0 (.glb): Blender, three.js, Unity and most viewers open it.

The file holds the dog's mesh in its common pose (the LBS rest mesh), the 43-joint skeleton as
nodes (named as the dataset), a skin (inverse bind matrices = the rest joint positions negated, up
to 4 weights per vertex, as `body.kinematics.linear_blend_skinning`) and one animation: per joint
the local rotation and translation of every frame, linear interpolation at `frame_time` seconds.

Axes: the poses are given in the camera frame (OpenCV: x right, y down, z forward; metres). glTF
is y-up, so the skeleton hangs under one node turned 180 degrees about x (y up, z towards the
camera): a viewer shows the dog upright as the camera saw it, the same turn as our BVH export. The
skinned mesh's node is a second scene root (glTF ignores a skinned mesh node's own transforms; the
turn reaches the mesh through the joints). Given `to_world` (a (4, 4) rigid map camera -> world, e.g.
the floor frame), that node holds it instead (named "camera_to_world").

The file passes the Khronos glTF validator with no errors or warnings (scripts/check_gltf.sh): joint
slots with zero weight name joint 0, and the skinned mesh node is not a child of another node.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from ..body.kinematics import rest_joints
from ..body.skeleton import JOINT_NAMES, PARENTS
from ..files import atomic_write
from ..framestore import block_rows, blocks, release

_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_TURN_XYZW = [1.0, 0.0, 0.0, 0.0]           # 180 degrees about x, glTF's (x, y, z, w) order


class _Buffer:
    """One binary buffer and its accessors, each view 4-byte aligned. A view's bytes are kept (`add`) or
    made when the file is written (`add_later`: a long animation's channels, never all in memory)."""

    def __init__(self):
        self.parts: list = []                     # bytes, or a function yielding the view's bytes
        self.length = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def _view(self, nbytes: int, part, target: int | None) -> None:
        pad = -self.length % 4
        if pad:
            self.parts.append(b"\0" * pad)
            self.length += pad
        view = {"buffer": 0, "byteOffset": self.length, "byteLength": nbytes}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.parts.append(part)
        self.length += nbytes

    def _accessor(self, count: int, kind: str, component: int, a: np.ndarray | None = None) -> int:
        acc = {"bufferView": len(self.views) - 1, "componentType": component, "count": count, "type": kind}
        if a is not None:
            flat = a.reshape(len(a), -1)
            acc["min"], acc["max"] = flat.min(0).tolist(), flat.max(0).tolist()
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def add(self, array: np.ndarray, kind: str, component: int, target: int | None = None,
            min_max: bool = False) -> int:
        a = np.ascontiguousarray(array, dtype=_DTYPES[component])
        self._view(a.nbytes, a.tobytes(), target)
        return self._accessor(len(a), kind, component, a if min_max else None)

    def add_later(self, count: int, kind: str, make) -> int:
        """A float accessor of `count` elements of `kind` whose bytes `make()` yields when written."""
        self._view(count * _WIDTH[kind] * 4, make, None)
        return self._accessor(count, kind, _FLOAT)

    def chunks(self):
        """The buffer's bytes, view by view, padded to 4 bytes."""
        for part in self.parts:
            yield from ((part,) if isinstance(part, bytes) else part())
        if self.length % 4:
            yield b"\0" * (-self.length % 4)


_DTYPES = {_FLOAT: "<f4", _USHORT: "<u2", _UINT: "<u4"}
_WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _world_node(to_world: np.ndarray | None) -> dict:
    """The skeleton's parent node: the 180-degree turn, or a (4, 4) rigid camera -> world map."""
    if to_world is None:
        return {"name": "camera_to_y_up", "rotation": _TURN_XYZW}
    from ..body.rotations import matrix_to_quat
    w, x, y, z = matrix_to_quat(np.asarray(to_world)[:3, :3])
    return {"name": "camera_to_world", "rotation": [float(x), float(y), float(z), float(w)],
            "translation": [float(v) for v in np.asarray(to_world)[:3, 3]]}


def glb_chunks(vertices_rest: np.ndarray, faces: np.ndarray, weights: np.ndarray, offsets: np.ndarray,
               quats: np.ndarray, root_pos: np.ndarray, translations: np.ndarray | None, frame_time: float,
               to_world: np.ndarray | None = None):
    """The .glb file's bytes, in pieces: the animation's channels are made a block of frames at a time
    as they are written, so a long sequence (quats etc. memory-mapped, `framestore`) is never in memory.

    vertices_rest (V, 3) the LBS rest mesh, faces (F, 3), weights (V, 43) rows summing to 1 (the 4
    largest are kept and renormalised), offsets (43, 3) the FK rest offsets, quats (T, 43, 4) local
    rotations (w, x, y, z), root_pos (T, 3), translations (T, 43, 3) or None; all in the camera frame.
    to_world: (4, 4) rigid camera -> world for the skeleton's parent node, None for the 180-degree turn."""
    T, J = quats.shape[:2]
    buf = _Buffer()
    # skin weights: the 4 largest per vertex
    top = np.argsort(-weights, axis=1)[:, :4]
    w4 = np.take_along_axis(weights, top, 1)
    w4 = (w4 / np.maximum(w4.sum(1, keepdims=True), 1e-12)).astype("<f4")
    top = np.where(w4 > 0, top, 0)            # glTF: a joint with zero weight must be joint 0
    mesh = {"primitives": [{"attributes": {
        "POSITION": buf.add(vertices_rest, "VEC3", _FLOAT, 34962, min_max=True),
        "JOINTS_0": buf.add(top, "VEC4", _USHORT, 34962),
        "WEIGHTS_0": buf.add(w4, "VEC4", _FLOAT, 34962)},
        "indices": buf.add(np.asarray(faces).reshape(-1), "SCALAR", _UINT, 34963), "mode": 4}]}
    rest = rest_joints(offsets)
    ibm = np.tile(np.eye(4), (J, 1, 1))
    ibm[:, :3, 3] = -rest
    ibm_acc = buf.add(ibm.transpose(0, 2, 1).reshape(J, 16), "MAT4", _FLOAT)       # glTF: column-major
    # nodes: 0 = the turn to y-up (parent of the skeleton), 1 = the mesh, 2.. = joints. The skinned
    # mesh node is a scene root of its own (glTF: a skinned mesh ignores its node's transforms, so
    # the validator wants it unparented); the turn reaches the mesh through the joints.
    joint_node = lambda j: 2 + j
    nodes = [_world_node(to_world) | {"children": [joint_node(0)]}, {"name": "dog", "mesh": 0, "skin": 0}]
    for j in range(J):
        node = {"name": JOINT_NAMES[j], "translation": [float(v) for v in offsets[j]]}   # offsets[0] = rest root
        kids = [joint_node(c) for c in range(J) if PARENTS[c] == j]
        if kids:
            node["children"] = kids
        nodes.append(node)
    # animation: per joint its rotations (x, y, z, w, unit) and local translations (offset + ours; the
    # root's position for the root), each made block by block when written
    times = buf.add(np.arange(T) * frame_time, "SCALAR", _FLOAT, min_max=True)

    def rotations(j):
        for _, (q,) in block_rows(quats):
            q_xyzw = np.concatenate([q[:, j, 1:], q[:, j, :1]], -1)
            q_xyzw /= np.linalg.norm(q_xyzw, axis=-1, keepdims=True)
            yield q_xyzw.astype("<f4").tobytes()

    def local_translations(j):
        for s in blocks(T):
            if j == 0:
                t = np.array(root_pos[s], dtype=np.float64)
            else:
                t = np.broadcast_to(offsets[j], (s.stop - s.start, 3)).copy()
                if translations is not None:
                    t += translations[s, j]
            release(root_pos, translations)             # None and in-memory arrays: nothing to do
            yield t.astype("<f4").tobytes()

    samplers, channels = [], []
    for j in range(J):
        for path, make, kind in (("rotation", lambda j=j: rotations(j), "VEC4"),
                                 ("translation", lambda j=j: local_translations(j), "VEC3")):
            samplers.append({"input": times, "output": buf.add_later(T, kind, make), "interpolation": "LINEAR"})
            channels.append({"sampler": len(samplers) - 1, "target": {"node": joint_node(j), "path": path}})
    doc = {"asset": {"version": "2.0", "generator": "rgbddog"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
           "nodes": nodes, "meshes": [mesh],
           "skins": [{"joints": [joint_node(j) for j in range(J)], "inverseBindMatrices": ibm_acc,
                      "skeleton": joint_node(0)}],
           "animations": [{"name": "fit", "samplers": samplers, "channels": channels}],
           "accessors": buf.accessors, "bufferViews": buf.views, "buffers": [{"byteLength": buf.length}]}
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    bin_length = buf.length + (-buf.length % 4)
    total = 12 + 8 + len(js) + 8 + bin_length
    yield struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js
    yield struct.pack("<I4s", bin_length, b"BIN\0")
    yield from buf.chunks()


def glb_bytes(*args, **kwargs) -> bytes:
    """`glb_chunks` joined: the whole file in memory (short sequences, tests)."""
    return b"".join(glb_chunks(*args, **kwargs))


def write_glb(path: str | Path, *args, **kwargs) -> Path:
    """`glb_chunks(*args)` written atomically to `path`, piece by piece."""
    def write(f):
        for piece in glb_chunks(*args, **kwargs):
            f.write(piece)
    return atomic_write(path, write)
