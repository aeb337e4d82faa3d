import numpy as np
import torch

from rgbddog.body import rotations as rot
from rgbddog.body.kinematics import (forward_kinematics, forward_kinematics_torch, linear_blend_skinning,
                                     linear_blend_skinning_torch, offsets_from_joints, rest_joints)


def _random_pose(rng, B=4):
    q = rot.axis_angle_to_quat(rng.normal(0, 0.4, (B, 43, 3)))
    return q, rng.normal(0, 1, (B, 3)), rng.normal(0, 0.01, (B, 43, 3))


def test_rotation_conversions_round_trip():
    rng = np.random.default_rng(1)
    aa = rng.normal(0, 1, (100, 3))
    q = rot.axis_angle_to_quat(aa)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1)
    assert np.allclose(rot.quat_to_matrix(rot.matrix_to_quat(rot.quat_to_matrix(q))), rot.quat_to_matrix(q))
    assert np.allclose(rot.quat_to_matrix(rot.axis_angle_to_quat(rot.quat_to_axis_angle(q))), rot.quat_to_matrix(q))
    m = rot.quat_to_matrix(q)
    for order in ("ZXY", "ZYX", "XYZ"):
        assert np.allclose(rot.euler_to_matrix(rot.matrix_to_euler(m, order), order), m, atol=1e-10)
    a, b = q[:50], q[50:]
    assert np.allclose(rot.quat_to_matrix(rot.quat_multiply(a, b)), rot.quat_to_matrix(a) @ rot.quat_to_matrix(b))


def test_identity_pose_gives_rest_joints(dogs):
    dog = dogs["beagle"]
    q = np.tile([1.0, 0, 0, 0], (1, 43, 1))
    joints, transforms = forward_kinematics(dog.offsets, q, dog.offsets[0][None])
    assert np.allclose(joints[0], rest_joints(dog.offsets))
    assert np.allclose(offsets_from_joints(rest_joints(dog.offsets)), dog.offsets)
    assert np.allclose(transforms[0, :, :3, :3], np.eye(3))


def test_axis_angle_accepted_and_bone_lengths_kept(dogs):
    dog = dogs["beagle"]
    rng = np.random.default_rng(2)
    aa = rng.normal(0, 0.5, (3, 43, 3))
    j_aa, _ = forward_kinematics(dog.offsets, aa, np.zeros((3, 3)))
    j_q, _ = forward_kinematics(dog.offsets, rot.axis_angle_to_quat(aa), np.zeros((3, 3)))
    assert np.allclose(j_aa, j_q)
    from rgbddog.body.skeleton import bone_lengths
    assert np.allclose(bone_lengths(j_q), np.linalg.norm(dog.offsets[1:], axis=1))


def test_numpy_and_torch_agree_and_torch_is_differentiable(dogs):
    dog = dogs["beagle"]
    rng = np.random.default_rng(3)
    q, root, tr = _random_pose(rng)
    j_np, T_np = forward_kinematics(dog.offsets, q, root, tr)
    v_np = linear_blend_skinning(dog.vertices_common, dog.weights, T_np, dog.rest_joints)
    qt = torch.tensor(q, requires_grad=True)
    j_t, T_t = forward_kinematics_torch(torch.tensor(dog.offsets), qt, torch.tensor(root), torch.tensor(tr))
    v_t = linear_blend_skinning_torch(torch.tensor(dog.vertices_common), torch.tensor(dog.weights), T_t,
                                      torch.tensor(dog.rest_joints))
    assert np.allclose(j_t.detach().numpy(), j_np, atol=1e-10)
    assert np.allclose(T_t.detach().numpy(), T_np, atol=1e-10)
    assert np.allclose(v_t.detach().numpy(), v_np, atol=1e-10)
    v_t.sum().backward()
    assert torch.isfinite(qt.grad).all() and qt.grad.abs().sum() > 0


def test_lbs_identity_is_rest_mesh_and_rigid_motion_is_rigid(dogs):
    dog = dogs["dachshund"]
    q = np.tile([1.0, 0, 0, 0], (1, 43, 1))
    assert np.allclose(dog.pose(q, dog.offsets[0][None])[0], dog.vertices_common)
    # a root rotation alone moves the mesh rigidly
    q2 = q.copy()
    q2[0, 0] = rot.axis_angle_to_quat(np.array([0.0, 1.0, 0.0]))
    R = rot.quat_to_matrix(q2[0, 0])
    moved = dog.pose(q2, dog.offsets[0][None])[0]
    expected = (dog.vertices_common - dog.offsets[0]) @ R.T + dog.offsets[0]
    assert np.allclose(moved, expected)
