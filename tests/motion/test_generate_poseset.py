import numpy as np
import pytest

from rgbddog.body.skeleton import JOINT_INDEX as J, MIRROR, rotation_limits
from rgbddog.errors import InputError
from rgbddog.motion.generate import ACTIONS, ActionSpec, generate
from rgbddog.motion.ik import dof_mask
from rgbddog.motion.poseset import mirror_motion, mirror_quats, remove_near_duplicates
from rgbddog.prior.features import PRIOR_JOINTS, prior_features
from rgbddog.motion.retarget import TOES, contacts, foot_skating
from rgbddog.body.rotations import quat_multiply, quat_to_axis_angle


@pytest.fixture(scope="module")
def generated(dogs):
    dog = dogs["beagle"]
    # the first 11 actions; the pose families after them (lie_side ... turn_sharp) are checked, on three
    # dogs at a lower frame rate, in test_pose_families.py (generating them here too cost ~100 s)
    return {a: generate(dog, ActionSpec(a, seconds=1.5)) for a in ACTIONS[:11]}


def test_every_action_is_plausible(dogs, generated):
    dog = dogs["beagle"]
    lim = rotation_limits()
    for action, (m, props) in generated.items():
        joints = m.joints()
        assert np.isfinite(joints).all(), action
        assert joints[..., 1].min() > -0.01, action                      # nothing below the floor
        toes = joints[:, list(TOES)]
        assert foot_skating(toes, contacts(toes, 60)) < 2.0, action       # planted feet stay put (mm/frame)
        # rotations stay within the anatomical ranges (small slack: the limits are soft in the IK)
        delta = quat_multiply(dog.neutral_quats[None] * [1, -1, -1, -1], m.quats)
        omega = quat_to_axis_angle(delta)[:, 1:]
        over = np.maximum(omega - lim[1:, :, 1], 0) + np.maximum(lim[1:, :, 0] - omega, 0)
        assert (over * dof_mask()[1:]).max() < np.radians(15), action
        # left legs stay left of right legs (in the body's own frame)
        R0 = m.quats[:, 0]
        from rgbddog.body.rotations import quat_to_matrix
        local = np.einsum("fji,fkj->fki", quat_to_matrix(R0), toes - joints[:, :1])
        assert (local[:, 0, 0] > local[:, 1, 0]).all() and (local[:, 2, 0] > local[:, 3, 0]).all(), action
    assert len(generated["poles"][1]) >= 2 and len(generated["table"][1]) == 1


def test_moving_actions_move_and_standing_ones_stay(generated):
    for a in ("walk", "trot", "poles"):
        m = generated[a][0]
        assert m.root_pos[-1, 2] - m.root_pos[0, 2] > 0.3, a
    for a in ("sit", "look_around", "shake", "tail_wag"):
        m = generated[a][0]
        assert np.abs(m.root_pos[-1, [0, 2]] - m.root_pos[0, [0, 2]]).max() < 0.15, a
    sit = generated["sit"][0].joints()
    assert sit[-1, 0, 1] < 0.8 * sit[0, 0, 1]                            # the hips go down
    table = generated["table"][0].joints()
    assert table[:, J["lFinger"], 1].max() > 0.2                        # front paws on the table


def test_bad_action_spec():
    with pytest.raises(InputError, match="unknown action"):
        ActionSpec("moonwalk").validate()
    with pytest.raises(InputError, match="seconds"):
        ActionSpec("walk", seconds=0.0).validate()


def test_mirroring_is_an_involution_and_mirrors_joints(dogs, generated):
    m = generated["walk"][0]
    mm = mirror_motion(mirror_motion(m))
    assert np.allclose(mm.joints(), m.joints(), atol=1e-9)
    mirrored = mirror_motion(m).joints()
    expected = m.joints()[:, MIRROR] * [-1, 1, 1]
    assert np.allclose(mirrored, expected, atol=1e-6)
    assert np.allclose(mirror_quats(mirror_quats(m.quats)), m.quats)


def test_near_duplicate_removal(generated):
    q = generated["trot"][0].quats
    kept = remove_near_duplicates(q, 0.1)
    assert kept[0] == 0 and 1 < len(kept) < len(q)
    still = np.repeat(q[:1], 10, axis=0)
    assert len(remove_near_duplicates(still, 0.1)) == 1


def test_prior_features_exclude_ears(generated):
    m = generated["walk"][0]
    X = prior_features(m.quats, m.translations)
    assert X.shape == (m.num_frames, 4 * len(PRIOR_JOINTS) + 6)
    for ear in ("lEarInner", "rEarInner", "lEarOuter", "rEarOuter"):
        assert J[ear] not in PRIOR_JOINTS
    # the 83 degrees of freedom the paper's prior sees, as quaternions + shoulder translations
    from rgbddog.body.skeleton import dof_table, JOINT_NAMES
    assert sum(dof_table()[JOINT_NAMES[j]] for j in PRIOR_JOINTS) + 6 == 83


def test_jitter_legs_moves_each_leg_alone_within_the_ranges(dogs, generated):
    """Leg jitter (a training augmentation): only the legs' joints turn, each leg by its own change, no joint
    past its anatomical range (or past where the motion already had it), no paw below the frame's lowest paw
    before; amplitude 0 gives the motion back; the same seed the same motion."""
    from rgbddog.body.rotations import matrix_to_rotvec, quat_to_matrix
    from rgbddog.body.skeleton import LEG_CHAINS
    from rgbddog.motion.poseset import jitter_legs
    dog = dogs["beagle"]
    m, _ = generated["walk"]
    out = jitter_legs(m, dog.neutral_quats, 0.8, np.random.default_rng(1))
    again = jitter_legs(m, dog.neutral_quats, 0.8, np.random.default_rng(1))
    np.testing.assert_array_equal(out.quats, again.quats)
    np.testing.assert_allclose(jitter_legs(m, dog.neutral_quats, 0.0, np.random.default_rng(1)).joints(), m.joints(),
                               atol=1e-9)
    legs = sorted(j for pair in LEG_CHAINS for chain in pair for j in chain)
    others = [j for j in range(43) if j not in legs]
    np.testing.assert_array_equal(out.quats[:, others], m.quats[:, others])
    neutral = quat_to_matrix(dog.neutral_quats)
    omega = lambda q: matrix_to_rotvec(np.swapaxes(neutral, -1, -2)[None] @ quat_to_matrix(q))
    before, after, lim = omega(m.quats), omega(out.quats), rotation_limits()
    lo, hi = np.minimum(lim[..., 0], before), np.maximum(lim[..., 1], before)
    assert (after >= lo - 1e-6).all() and (after <= hi + 1e-6).all()
    assert np.abs(after - before).max() > 0.3                          # the legs did move
    paws = [chain[-1] for pair in LEG_CHAINS for chain in pair]
    assert (out.joints()[:, paws, 1].min(1) >= m.joints()[:, paws, 1].min(1) - 1e-9).all()
    # each leg has its own change: the four paws' moves (from the root) are not one another's
    rel = lambda mo: mo.joints()[:, paws] - mo.joints()[:, :1]
    change = np.linalg.norm(rel(out) - rel(m), axis=-1)              # (F, 4)
    corr = np.corrcoef(change.T)
    assert np.abs(corr[np.triu_indices(4, 1)]).max() < 0.95
