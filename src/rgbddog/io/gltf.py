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

_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_TURN_XYZW = [1.0, 0.0, 0.0, 0.0]           # 180 degrees about x, glTF's (x, y, z, w) order


class _Buffer:
    """One binary buffer and its accessors, each view 4-byte aligned."""

    def __init__(self):
        self.data = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, array: np.ndarray, kind: str, component: int, target: int | None = None,
            min_max: bool = False) -> int:
        dtype = {_FLOAT: "<f4", _USHORT: "<u2", _UINT: "<u4"}[component]
        a = np.ascontiguousarray(array, dtype=dtype)
        while len(self.data) % 4:
            self.data.append(0)
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": a.nbytes}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.data += a.tobytes()
        acc = {"bufferView": len(self.views) - 1, "componentType": component, "count": len(a), "type": kind}
        if min_max:
            flat = a.reshape(len(a), -1)
            acc["min"], acc["max"] = flat.min(0).tolist(), flat.max(0).tolist()
        self.accessors.append(acc)
        return len(self.accessors) - 1


def _world_node(to_world: np.ndarray | None) -> dict:
    """The skeleton's parent node: the 180-degree turn, or a (4, 4) rigid camera -> world map."""
    if to_world is None:
        return {"name": "camera_to_y_up", "rotation": _TURN_XYZW}
    from ..body.rotations import matrix_to_quat
    w, x, y, z = matrix_to_quat(np.asarray(to_world)[:3, :3])
    return {"name": "camera_to_world", "rotation": [float(x), float(y), float(z), float(w)],
            "translation": [float(v) for v in np.asarray(to_world)[:3, 3]]}


def glb_bytes(vertices_rest: np.ndarray, faces: np.ndarray, weights: np.ndarray, offsets: np.ndarray,
              quats: np.ndarray, root_pos: np.ndarray, translations: np.ndarray | None, frame_time: float,
              to_world: np.ndarray | None = None) -> bytes:
    """The .glb file's bytes.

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
    # animation
    times = buf.add(np.arange(T) * frame_time, "SCALAR", _FLOAT, min_max=True)
    local_t = np.broadcast_to(offsets, (T, J, 3)).copy()
    if translations is not None:
        local_t += translations
    local_t[:, 0] = root_pos
    q_xyzw = np.concatenate([quats[..., 1:], quats[..., :1]], -1)
    q_xyzw /= np.linalg.norm(q_xyzw, axis=-1, keepdims=True)
    samplers, channels = [], []
    for j in range(J):
        for path, values, kind in (("rotation", q_xyzw[:, j], "VEC4"), ("translation", local_t[:, j], "VEC3")):
            samplers.append({"input": times, "output": buf.add(values, kind, _FLOAT), "interpolation": "LINEAR"})
            channels.append({"sampler": len(samplers) - 1, "target": {"node": joint_node(j), "path": path}})
    doc = {"asset": {"version": "2.0", "generator": "rgbddog"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
           "nodes": nodes, "meshes": [mesh],
           "skins": [{"joints": [joint_node(j) for j in range(J)], "inverseBindMatrices": ibm_acc,
                      "skeleton": joint_node(0)}],
           "animations": [{"name": "fit", "samplers": samplers, "channels": channels}],
           "accessors": buf.accessors, "bufferViews": buf.views, "buffers": [{"byteLength": len(buf.data)}]}
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    bin_ = bytes(buf.data) + b"\0" * (-len(buf.data) % 4)
    total = 12 + 8 + len(js) + 8 + len(bin_)
    return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js
            + struct.pack("<I4s", len(bin_), b"BIN\0") + bin_)


def write_glb(path: str | Path, *args, **kwargs) -> Path:
    """`glb_bytes(*args)` written atomically to `path`."""
    data = glb_bytes(*args, **kwargs)
    return atomic_write(path, lambda f: f.write(data))
