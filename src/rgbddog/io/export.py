"""Write a dog body to files other tools open: OBJ mesh, BVH skeleton, NPZ arrays."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..body.dog import Dog
from ..body.skeleton import JOINT_NAMES, PARENTS
from .bvh import neutral_motion, write_bvh
from ..files import atomic_savez, atomic_write_text


def obj_text(vertices: np.ndarray, faces: np.ndarray) -> str:
    """Wavefront OBJ of a triangle mesh (metres, y up)."""
    import trimesh
    return trimesh.Trimesh(vertices, faces, process=False).export(file_type="obj")


def export_dog(dog: Dog, out_dir: Path) -> list[Path]:
    """Write out_dir/<name>.obj, .bvh and .npz; returns the paths.

    The npz holds faces (F, 3), weights (V, 43), parents (43,), joint_names,
    vertices (V, 3) standing, vertices_common (V, 3), offsets (43, 3),
    neutral_quats (43, 4) (w, x, y, z), neutral_joints (43, 3) and params (JSON).
    """
    out_dir = Path(out_dir)
    base = out_dir / dog.name
    obj = atomic_write_text(base.with_suffix(".obj"), obj_text(dog.neutral_vertices, dog.faces))
    bvh = base.with_suffix(".bvh")
    write_bvh(bvh, neutral_motion(dog))
    params = json.dumps(dog.params.to_dict() if dog.params is not None else None)
    npz = atomic_savez(base.with_suffix(".npz"), faces=dog.faces.astype(np.int32), weights=dog.weights.astype(np.float32),
                       parents=PARENTS, joint_names=np.array(JOINT_NAMES), vertices=dog.neutral_vertices,
                       vertices_common=dog.vertices_common, offsets=dog.offsets, neutral_quats=dog.neutral_quats,
                       neutral_joints=dog.neutral_joints, params=np.array(params))
    return [obj, bvh, npz]
