"""A dog body: skeleton in the common pose, rotations to its stance, skinned mesh.

`make_dog(params)` builds one from shape parameters; the PCA shape model
(`rgbddog.body.shape_model`) builds one from coefficients. Both give a `Dog`.

Units: metres; body frame x left, y up, z forward; ground at y = 0.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .kinematics import forward_kinematics, linear_blend_skinning, rest_joints, skinning_matrices
from .mesh import body_primitives, skinning_weights, template, transfer_template
from .params import DogParams, check_anatomy
from .skeleton import JOINT_INDEX as J
from .stance import common_pose, neutral_joints


@dataclass(frozen=True, eq=False)
class Dog:
    """One dog's body model.

    offsets (43, 3): bone offsets in the common pose (offsets[0] = the root's
        position in the neutral stance); the FK rest pose.
    neutral_quats (43, 4): local rotations from the common pose to the stance.
    vertices_common (V, 3): mesh in the common pose (the LBS rest mesh).
    faces (F, 3): shared by every dog made by `make_dog` or the shape model (the template's);
        a dog from another mesh (`motion.external_bind`) has that mesh's own.
    weights (V, 43): skinning weights, rows sum to 1, at most 4 non-zero.
    """
    name: str
    offsets: np.ndarray
    neutral_quats: np.ndarray
    vertices_common: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    params: DogParams | None = None

    @functools.cached_property
    def rest_joints(self) -> np.ndarray:
        """(43, 3) joints in the common pose."""
        return rest_joints(self.offsets)

    @functools.cached_property
    def neutral_joints(self) -> np.ndarray:
        """(43, 3) joints standing: FK of the neutral rotations."""
        return forward_kinematics(self.offsets, self.neutral_quats[None], self.offsets[0][None])[0][0]

    @functools.cached_property
    def neutral_vertices(self) -> np.ndarray:
        """(V, 3) the standing mesh: LBS of the common mesh by the neutral rotations."""
        return self.pose(self.neutral_quats[None], self.offsets[0][None])[0]

    @property
    def bone_lengths(self) -> np.ndarray:
        """(42,) bone lengths (neutral, no shoulder/ear translation)."""
        return np.linalg.norm(self.offsets[1:], axis=1)

    def pose(self, quats, root_pos, translations=None) -> np.ndarray:
        """Skinned mesh (B, V, 3) for local rotations (B, 43, 4) and root positions (B, 3)."""
        _, transforms = forward_kinematics(self.offsets, quats, root_pos, translations)
        return linear_blend_skinning(self.vertices_common, self.weights, transforms, self.rest_joints)


def measure_withers_height(vertices: np.ndarray, joints: np.ndarray) -> float:
    """Top of the mesh above the shoulder blades (joints lShoulder/rShoulder), metres."""
    z = joints[[J["lShoulder"], J["rShoulder"]], 2].mean()
    span = joints[:, 1].max() - joints[:, 1].min()
    band = np.abs(vertices[:, 2] - z) < 0.03 * span
    return float(vertices[band, 1].max())


#: joints whose vertices make the fore and the rear end of the trunk for the body length (no neck, head, tail)
FRONT_TRUNK = ("spine01", "spine02", "lShoulder", "rShoulder", "lArm", "rArm")
REAR_TRUNK = ("root", "spine01", "lLeg", "rLeg")


def midline_section(vertices: np.ndarray, faces: np.ndarray, per_segment: int = 8) -> np.ndarray:
    """(N, 3) points of a mesh's cross-section with the midline plane x = 0 (the polyline of triangle
    edges crossing the plane, each segment sampled at `per_segment` points), metres."""
    import trimesh
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    seg = trimesh.intersections.mesh_plane(mesh, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    s = np.linspace(0.0, 1.0, per_segment)[:, None, None]
    return (seg[None, :, 0] * (1 - s) + seg[None, :, 1] * s).reshape(-1, 3)


def section_top(section: np.ndarray, z: float, y_lo: float, y_hi: float, tol: float) -> float:
    """Top of a midline section (N, 3) at forward position z (+- tol) between y_lo and y_hi, metres; NaN
    where the section has no point there."""
    sel = (np.abs(section[:, 2] - z) < tol) & (section[:, 1] > y_lo) & (section[:, 1] < y_hi)
    return float(section[sel, 1].max()) if sel.any() else float("nan")


def measure_withers_back(section: np.ndarray, joints: np.ndarray, height: float) -> float:
    """Withers height as the breed standards measure it, metres: the topline of the midline section
    (`midline_section`) immediately behind the shoulder blades, 10 % of `height` (the dog's height, m)
    behind the scapula tops (joints l/rShoulder)."""
    z = joints[[J["lShoulder"], J["rShoulder"]], 2].mean() - 0.10 * height
    return section_top(section, z, 0.3 * height, 1.6 * height, 0.004 * np.ptp(joints[:, 2]))


def measure_body_length(vertices: np.ndarray, weights: np.ndarray, joints: np.ndarray,
                        height: float) -> tuple[float, float, float]:
    """Point of shoulder to point of buttock on the mesh, horizontal, metres: (length, z of the point of
    shoulder, z of the point of buttock). The most forward vertex of the trunk and shoulders (skinned mostly
    to `FRONT_TRUNK`) within 5 % of `height` of the shoulder joint's height (lArm), to the most rearward
    of the trunk and thighs (`REAR_TRUNK`, not the tail) within 5 % of the hip joint's (lLeg).
    vertices (V, 3), weights (V, 43), joints (43, 3)."""
    dominant = np.argmax(weights, axis=1)
    y_sh, y_hip = joints[J["lArm"], 1], joints[J["lLeg"], 1]
    front = np.isin(dominant, [J[n] for n in FRONT_TRUNK]) & (np.abs(vertices[:, 1] - y_sh) < 0.05 * height)
    rear = np.isin(dominant, [J[n] for n in REAR_TRUNK]) & (np.abs(vertices[:, 1] - y_hip) < 0.05 * height)
    z_f, z_r = float(vertices[front, 2].max()), float(vertices[rear, 2].min())
    return z_f - z_r, z_f, z_r


def _standing_body(params: DogParams, anatomy: int, trunk_length: float | None = None):
    """Anatomy 2's designed dog before scaling: (joints (43, 3), vertices (V, 3), weights (V, 43)), paws
    on the ground."""
    X = neutral_joints(params, anatomy, trunk_length)
    prims = body_primitives(params, X, anatomy=anatomy, trunk_length=trunk_length)
    verts = transfer_template(prims, anatomy=anatomy)
    weights = skinning_weights(verts, prims, params.withers_height)
    lift = -verts[:, 1].min()
    return X + [0.0, lift, 0.0], verts + [0.0, lift, 0.0], weights


def _make_dog_v2(params: DogParams) -> Dog:
    """Anatomy 2 (docs/anatomy.md, G1 and G3): built twice. The first build's mesh body length (point of
    shoulder to point of buttock) against the asked body_length_ratio x its standards' withers gives the
    excess the capsules add in front of and behind the joints; the second build shortens the trunk by it.
    Then, as version 1, the design is scaled, here so that the withers behind the shoulder blades
    (`measure_withers_back`) is the asked height."""
    faces = template().faces
    X, verts, weights = _standing_body(params, 2)
    H = measure_withers_back(midline_section(verts, faces), X, params.withers_height)
    excess = measure_body_length(verts, weights, X, H)[0] - params.body_length_ratio * H
    trunk = max(params.body_length_ratio * params.withers_height - excess, 0.5 * params.withers_height)
    X, verts, weights = _standing_body(params, 2, trunk)
    scale = params.withers_height / measure_withers_back(midline_section(verts, faces), X, params.withers_height)
    return dog_from_standing(params.name, X * scale, verts * scale, faces, weights, params)


def make_dog(params: DogParams, joints: np.ndarray | None = None, anatomy: int = 1) -> Dog:
    """Build the body of a dog from checked parameters (~1 s; anatomy 2 without joints ~2 s).

    joints (43, 3): a standing skeleton to use instead of the one the
    parameters design (e.g. fitted to a motion capture); the parameters then
    only shape the flesh, and the withers height is what the skeleton gives.
    anatomy: 1 (default) the dogs of the training data in use; 2 the revised generator of docs/anatomy.md
    (withers measured behind the shoulder blades, body length on the mesh, neck, head and limbs).
    """
    params = params.validate()
    anatomy = check_anatomy(anatomy)
    if anatomy == 2 and joints is None:
        return _make_dog_v2(params)
    X = neutral_joints(params) if joints is None else np.asarray(joints, dtype=np.float64)
    prims = body_primitives(params, X, anatomy=anatomy)
    verts = transfer_template(prims, anatomy=anatomy)
    weights = skinning_weights(verts, prims, params.withers_height)
    lift = -verts[:, 1].min()                 # paws touch the ground plane y = 0
    X = X + [0.0, lift, 0.0]
    verts = verts + [0.0, lift, 0.0]
    # the design is linear in size: scale it so the mesh's withers are exactly the asked height
    if joints is None:
        scale = params.withers_height / measure_withers_height(verts, X)
        X, verts = X * scale, verts * scale
    return dog_from_standing(params.name, X, verts, template().faces, weights, params)


def dog_from_standing(name: str, joints: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                      weights: np.ndarray, params: DogParams | None = None) -> Dog:
    """A Dog from its standing skeleton (43, 3) and standing mesh (V, 3) with faces (F, 3) and skinning
    weights (V, 43) (rows summing to 1): the common pose of the skeleton (`stance.common_pose`) and the
    mesh un-posed into it. `make_dog` ends here; `motion.external_bind` builds other people's meshes
    with it (their own vertex count and faces)."""
    X = np.asarray(joints, dtype=np.float64)
    offsets, quats = common_pose(X)
    # un-pose the standing mesh into the common pose: invert each vertex's blended transform
    _, transforms = forward_kinematics(offsets, quats[None], X[0][None])
    A = np.einsum("vj,jik->vik", weights, skinning_matrices(transforms, rest_joints(offsets))[0])
    verts_common = np.linalg.solve(A[:, :, :3], (vertices - A[:, :, 3])[..., None])[..., 0]
    return Dog(name, offsets, quats, verts_common, faces, weights, params)
