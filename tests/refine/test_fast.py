import numpy as np
import pytest

from rgbddog.body.kinematics import forward_kinematics
from rgbddog.body.skeleton import bone_lengths
from rgbddog.errors import InputError
from rgbddog.motion.generate import ActionSpec, generate
from rgbddog.refine.fast import (BONE_MIRROR, FastConfig, FastRefiner, fast_refine, project_bone_lengths,
                                 robust_bone_lengths, smooth_sequence)


@pytest.fixture(scope="module")
def walk(dogs):
    """A beagle's walk (30 fps, 40 frames) in a camera-like frame, its true bones, and the joints with 2 cm noise."""
    dog = dogs["beagle"]
    m = generate(dog, ActionSpec("walk", 2.0, seed=3))[0]
    f = np.arange(0, 80, 2)
    gt, _ = forward_kinematics(m.offsets, m.quats[f], m.root_pos[f], m.translations[f])
    gt = gt + np.array([0.0, 0.0, 2.5])
    noisy = gt + np.random.default_rng(0).normal(0, 0.02, gt.shape)
    return gt, noisy, dog.bone_lengths


def _err_mm(a, b):
    return 1000 * float(np.linalg.norm(a - b, axis=-1).mean())


def test_projection_reaches_the_lengths_and_holds_confident_joints():
    rng = np.random.default_rng(1)
    x = rng.normal(0, 0.2, (5, 43, 3))
    target = np.full(42, 0.1)
    out = project_bone_lengths(x, target, np.ones((5, 43)), iters=300)
    assert np.abs(bone_lengths(out) - 0.1).max() < 1e-3
    # a joint with a tiny mobility (very confident) barely moves, the others take the correction
    mob = np.ones((5, 43))
    mob[:, 0] = 1e-6
    out = project_bone_lengths(x, target, mob, iters=10)
    assert np.abs(out[:, 0] - x[:, 0]).max() < 1e-4
    # NaN target lengths leave their bones alone; lengths already met stay put
    same = project_bone_lengths(x, bone_lengths(x)[0], np.ones((5, 43)), iters=5)
    assert np.allclose(same[0], x[0])
    assert np.allclose(project_bone_lengths(x, np.full(42, np.nan), np.ones((5, 43)), iters=5), x)


def test_batch_refinement_removes_noise(walk):
    gt, noisy, true_bones = walk
    scores = np.ones(noisy.shape[:2])
    out = fast_refine(noisy, scores)                                       # no fps: no smoothing
    before, after = _err_mm(noisy, gt), _err_mm(out, gt)
    lengths = robust_bone_lengths(noisy)
    assert np.allclose(lengths, lengths[BONE_MIRROR])                       # one length per left/right pair
    rel = np.median(np.abs(lengths - true_bones) / true_bones)
    print(f"2 cm noise: {before:.1f} mm -> {after:.1f} mm; median bone error {100 * rel:.0f}%")
    assert after < 0.92 * before
    smoothed = fast_refine(noisy, scores, FastConfig(smooth_s=0.03), fps=15.0)
    assert _err_mm(smoothed, gt) < after                                   # a slow walk at 15 fps: smoothing helps
    assert fast_refine(noisy, scores, FastConfig(iters=0), lengths=true_bones).tolist() == noisy.tolist()
    assert np.allclose(fast_refine(noisy, scores, FastConfig(smooth_s=0.0), fps=15.0), out)


def test_online_refiner_is_causal_and_converges_to_the_batch(walk):
    gt, noisy, _ = walk
    scores = np.ones(noisy.shape[:2])
    r = FastRefiner()
    online = np.stack([r.step(j, s) for j, s in zip(noisy, scores)])
    assert np.allclose(r.lengths, robust_bone_lengths(noisy))              # the same median once all are seen
    assert np.allclose(online[0], FastRefiner().step(noisy[0], scores[0]))  # frame 0 sees only itself
    assert _err_mm(online[10:], gt[10:]) < 0.9 * _err_mm(noisy[10:], gt[10:])
    r2 = FastRefiner(FastConfig(smooth_s=0.05), fps=15.0)
    assert np.isfinite(np.stack([r2.step(j, s) for j, s in zip(noisy, scores)])).all()


def test_bad_frames_and_input_errors(walk):
    gt, noisy, _ = walk
    x = noisy[:6].copy()
    x[2, 4] = np.nan
    x[3] = x[3, :1]                                                        # collapsed onto the root
    out = fast_refine(x, np.ones((6, 43)))
    assert np.isnan(out[2, 4]).all() and np.allclose(out[3], x[3]) and np.isfinite(out[[0, 1, 4, 5]]).all()
    r = FastRefiner()
    assert np.allclose(r.step(x[3], np.ones(43)), x[3]) and r.count == 0
    assert fast_refine(np.zeros((0, 43, 3)), np.zeros((0, 43))).shape == (0, 43, 3)
    with pytest.raises(InputError):
        fast_refine(noisy[:, :40], np.ones((len(noisy), 40)))
    with pytest.raises(InputError):
        fast_refine(noisy, np.ones((len(noisy), 43)), FastConfig(stiffness=0))
    with pytest.raises(InputError):
        FastRefiner().step(noisy[0], np.ones(42))
    with pytest.raises(InputError):
        FastRefiner(fps=0)
    with pytest.raises(InputError):
        fast_refine(noisy, np.ones((len(noisy), 43)), fps=-1.0)


def test_smoothing_is_weighted_by_scores():
    x = np.zeros((3, 43, 3))
    x[1] = 1.0
    s = np.ones((3, 43))
    s[1] = 1e-9                                                            # an unconfident middle frame
    assert np.abs(smooth_sequence(x, s, 1.0)[1]).max() < 1e-6
    assert np.allclose(smooth_sequence(x, s, 0.0), x)


def test_pose_basis_fit_recovers_a_basis_pose_and_helps_on_noise(walk, dogs):
    from scipy.spatial.transform import Rotation
    from rgbddog.refine.fast import fit_pose_basis, shipped_pose_basis
    gt, noisy, _ = walk
    dog = dogs["beagle"]
    basis = shipped_pose_basis(dog, 20)
    assert basis.mean.shape == (43, 3) and basis.components.shape == (20, 43, 3)
    c = np.random.default_rng(2).normal(size=(3, 20))
    R = Rotation.from_rotvec([[0.3, 2.0, -0.2], [0.0, -1.0, 0.1], [1.2, 0.0, 0.4]]).as_matrix()
    pose = basis.mean + np.tensordot(c, basis.components, 1)
    target = pose @ np.swapaxes(R, 1, 2) + np.array([0.2, -0.1, 2.5])
    fitted = fit_pose_basis(target, np.ones((3, 43)), basis, noise_m=1e-4, iters=200)   # the alternation is slow
    assert _err_mm(fitted, target) < 0.1
    scores = np.ones(noisy.shape[:2])
    lengths_only = fast_refine(noisy, scores, FastConfig(pose_components=0))
    with_pose = fast_refine(noisy, scores, FastConfig(), dog=dog)
    print(f"2 cm noise: {_err_mm(noisy, gt):.1f} mm, lengths {_err_mm(lengths_only, gt):.1f} mm, "
          f"pose + lengths {_err_mm(with_pose, gt):.1f} mm")
    assert _err_mm(with_pose, gt) < _err_mm(lengths_only, gt)
    assert np.allclose(fast_refine(noisy, scores), lengths_only)            # no dog: no pose fit


def test_online_refiner_estimates_its_dog_after_its_first_frames(walk):
    from rgbddog.refine.fast import UPDATE_ALWAYS
    gt, noisy, _ = walk
    r = FastRefiner(FastConfig(), fps=15.0)
    out = []
    for k, j in enumerate(noisy):
        out.append(r.step(j, np.ones(43)))
        assert (r.basis is None) == (k + 1 < UPDATE_ALWAYS)
    assert np.isfinite(np.stack(out)).all() and r.dog is not None
