import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from rgbddog.body.kinematics import forward_kinematics
from rgbddog.motion.generate import ActionSpec, generate
from rgbddog.body.rotations import best_rotation, rotvec_to_matrix_torch
from rgbddog.refine.config import FitConfig
from rgbddog.refine.fit import PriorFitter, adam, bad_frames, joint_weights

CAM = (365.0, 365.0, 256.0, 212.0)


def test_rotations():
    w = np.array([[0.3, -0.2, 1.1], [0.0, 0.0, 0.0]])
    assert np.allclose(rotvec_to_matrix_torch(torch.tensor(w)).numpy(), Rotation.from_rotvec(w).as_matrix(), atol=1e-6)
    rng = np.random.default_rng(0)
    src = rng.normal(size=(20, 3))
    R = Rotation.from_rotvec([0.4, 1.0, -0.3]).as_matrix()
    H = np.einsum("j,ja,jb->ab", np.ones(20), src, src @ R.T)
    assert np.allclose(best_rotation(H), R, atol=1e-9)


def test_the_fits_adam_is_torchs():
    """refine.fit.adam writes torch.optim.Adam's update out (to spare a cold predict torch._dynamo's
    import): the same steps on the same problem, with a tensor the loss does not use (no gradient)."""
    target = torch.linspace(-1.0, 2.0, 12).reshape(3, 4)
    start = [torch.zeros(3, 4), torch.ones(5), torch.full((2,), 0.5)]
    loss = lambda a, b: ((a - target) ** 2).sum(-1).abs() + (b ** 3).sum()
    ours = [x.clone().requires_grad_() for x in start]
    adam(ours, lambda: loss(ours[0], ours[1]), 40, lr=0.05)
    theirs = [x.clone().requires_grad_() for x in start]
    opt = torch.optim.Adam(theirs, lr=0.05)
    for _ in range(40):
        opt.zero_grad()
        loss(theirs[0], theirs[1]).sum().backward()
        opt.step()
    for a, b in zip(ours, theirs):
        assert torch.allclose(a, b, rtol=0, atol=1e-6), (a, b)
    assert not torch.equal(ours[0], start[0]) and torch.equal(ours[2], start[2])


@pytest.fixture(scope="module")
def setup(dogs):
    """The shipped prior and a new walk of a German shepherd (not a prior dog) from a camera, with 5 cm noise.
    (A prior fitted here on a few poses varies too much from run to run for a bound.)"""
    from rgbddog.shipped import prior_path
    from rgbddog.prior.pose_prior import load_prior
    from rgbddog.camera import orbit_pose
    dog = dogs["german_shepherd"]
    prior = load_prior(prior_path())
    test = generate(dog, ActionSpec("walk", 2.0, seed=7))[0]
    f = np.arange(0, test.num_frames, 8)
    J, _ = forward_kinematics(test.offsets, test.quats[f], test.root_pos[f], test.translations[f])
    R, tt = orbit_pose(test.root_pos.mean(0), 0.0, 60, 20, 2.5)
    gt = J @ R.T + tt
    noisy = gt + np.random.default_rng(0).normal(0, 0.05, gt.shape)
    uv = np.stack([CAM[0] * noisy[..., 0] / noisy[..., 2] + CAM[2], CAM[1] * noisy[..., 1] / noisy[..., 2] + CAM[3]], -1)
    return dog, prior, gt, noisy, uv


def _err_mm(a, b):
    return 1000 * float(np.linalg.norm(a - b, axis=-1).mean())


def test_prior_fit_removes_noise_and_flags_bad_frames(setup):
    dog, prior, gt, noisy, uv = setup
    bad = noisy.copy()
    bad[1, 5] = np.nan                                   # a NaN joint
    bad[3] = bad[3, :1]                                  # all joints collapsed onto the root
    assert list(np.flatnonzero(bad_frames(bad))) == [1, 3]
    res = PriorFitter(prior, dog, FitConfig()).fit(bad, uv, CAM)
    ok = ~res.flagged
    assert list(np.flatnonzero(res.flagged)) == [1, 3] and np.isnan(res.joints_cam[1]).all()
    before, after = _err_mm(noisy[ok], gt[ok]), _err_mm(res.joints_cam[ok], gt[ok])
    exact = PriorFitter(prior, dog, FitConfig()).fit(gt, uv, CAM)
    floor = _err_mm(exact.joints_cam, gt)
    print(f"5 cm noise: {before:.1f} mm -> prior fit {after:.1f} mm; fit to the exact joints {floor:.1f} mm")
    assert after < 0.75 * before and floor < 40, (before, after, floor)
    assert np.isfinite(res.loss[ok]).all() and (res.loss[ok] < 0.2).all()
    # the fitted skeleton is the dog's: bone lengths kept, the shoulders sliding at most 3 cm
    from rgbddog.body.skeleton import JOINT_INDEX, bone_lengths
    fitted = bone_lengths(res.joints_cam[ok])
    slide = [JOINT_INDEX["lShoulder"] - 1, JOINT_INDEX["rShoulder"] - 1]
    assert np.abs(fitted - dog.bone_lengths).max(0)[np.setdiff1d(np.arange(42), slide)].max() < 1e-4
    assert np.abs(fitted - dog.bone_lengths)[:, slide].max() < 0.03 * np.sqrt(3) + 1e-4


def test_warm_start_and_temporal_term(setup):
    dog, prior, gt, noisy, uv = setup
    cold = PriorFitter(prior, dog, FitConfig()).fit(noisy, uv, CAM)
    warm = PriorFitter(prior, dog, FitConfig(warm_start=True, temporal=0.5)).fit(noisy, uv, CAM)
    e_noisy, e_cold, e_warm = _err_mm(noisy, gt), _err_mm(cold.joints_cam, gt), _err_mm(warm.joints_cam, gt)
    print(f"noisy {e_noisy:.1f} mm, cold {e_cold:.1f} mm, warm + temporal {e_warm:.1f} mm")
    # Warm start (15 steps from the previous frame, a cold refit past 1.5x its loss) with the temporal term
    # tied to the previous fit is a tracking mode: it must still remove noise and stay near the batched
    # cold fit, not drift off. These frames are 7.5 fps apart, where docs/prior.md measured warm start
    # losing to the cold fit, so the bound is relative. Measured (seed 0, this input): noisy 80.0 mm,
    # cold 53.1 mm (0.66 x noisy), warm + temporal 73.3 mm (1.38 x cold); noise seeds 1 and 2: 1.33 and
    # 1.30 x cold. With 3 warm steps instead of 15 it was 78.3 mm (1.47 x cold).
    assert e_cold < 0.75 * e_noisy, (e_noisy, e_cold)
    assert e_warm < min(e_noisy, 1.5 * e_cold), (e_noisy, e_cold, e_warm)


def test_joint_weights_follow_bone_deviation(setup):
    dog, _, gt, _, _ = setup
    w = joint_weights(gt[:1], dog.bone_lengths)
    assert np.allclose(w[0, [0, 1, 2]], 5.0) and w[0, 22] == 0.0          # W1: root and spine 5, ear tip 0
    stretched = gt[:1].copy()
    stretched[0, 5] += [0.5, 0, 0]                                      # lForearm 50 cm off: its bone >2x long
    w = joint_weights(stretched, dog.bone_lengths)[0]
    assert 0 < w[5] < 0.5 * 0.8 and w[4] == 0.5                          # W1 of lForearm is 0.8, of lArm 0.5


def test_mesh_matching_leaves_no_cyclic_garbage(setup):
    """The matches of every frame and round build no reference cycles (a trimesh.Trimesh per frame did:
    they waited for the cyclic collector and the heap grew with the recording's length)."""
    import gc
    from rgbddog.refine.mesh_align import DepthCloud
    dog, prior, *_ = setup
    fitter = PriorFitter(prior, dog, FitConfig())
    rng = np.random.default_rng(0)
    clouds = [DepthCloud(rng.normal(size=(300, 3)), rng.normal(size=(300, 3))) for _ in range(6)]
    transforms = torch.eye(4).expand(6, 43, 4, 4).clone()
    gc.collect()
    gc.disable()
    try:
        vidx, pts, pw = fitter.match(transforms, clouds)
        assert (pw == 1).all() and vidx.shape == (6, fitter.cfg.mesh_pairs)
        assert gc.collect() == 0
    finally:
        gc.enable()


def test_writing_meshes_leaves_no_cyclic_garbage(setup, tmp_path):
    """An OBJ per frame through trimesh's export leaves reference cycles; write_meshes collects them."""
    import gc
    from rgbddog.refine.sequence import write_meshes
    dog, prior, gt, noisy, uv = setup
    fit = PriorFitter(prior, dog, FitConfig()).fit(gt[:3], uv[:3], CAM)
    gc.collect()
    gc.disable()
    try:
        assert write_meshes(tmp_path, dog, fit, np.arange(3)) == 3
        assert gc.collect() == 0
    finally:
        gc.enable()
    assert len(list(tmp_path.glob("*.obj"))) == 3
