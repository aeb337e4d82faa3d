"""The generated actions for poses real dogs take (issue 15): lying on a side, curled up, rolling over, bowing,
stretching, rearing up, sitting down and up, scratching, a sharp U-turn, galloping.

Each runs on a small, a large and a long dog; each must keep the dog's bones, stay above the floor, keep its
joints within their ranges as the IK does, and show its pose family's defining property at its key moment.
Clips are 3 s at 6 fps (the key moments are times, so a low frame rate only samples them more coarsely).
"""
import numpy as np
import pytest

from rgbddog.body.rotations import quat_multiply, quat_to_axis_angle, quat_to_matrix
from rgbddog.body.skeleton import JOINT_INDEX as J, NUM_JOINTS, PARENTS, TRANSLATING_JOINTS, rotation_limits
from rgbddog.motion import generate as G
from rgbddog.motion.ik import dof_mask

NEW = ("lie_side", "curl_up", "roll_over", "play_bow", "stretch_forward", "stretch_back", "rear_up", "sit_stand",
       "scratch", "turn_sharp", "gallop")
DOGS = ("chihuahua", "great_dane", "dachshund")
SECONDS, FPS = 3.0, 6.0


@pytest.fixture(scope="module")
def clips(dogs):
    return {(a, d): G.generate(dogs[d], G.ActionSpec(a, seconds=SECONDS, fps=FPS, seed=1)) for a in NEW for d in DOGS}


def _frames(m, start, stop):
    """Frame indices of the times [start, stop] (fractions of the clip)."""
    t = np.arange(m.num_frames) / FPS
    return np.flatnonzero((t >= start * SECONDS) & (t <= stop * SECONDS))


def _axes(m):
    """(F, 3, 3) the trunk's axes in the world: columns x (left), y (up), z (forward) of the root's rotation."""
    return quat_to_matrix(m.quats[:, 0])


def _length(dog):
    """The dog's length, nose to tail base, standing (m)."""
    X = dog.neutral_joints
    return float(np.linalg.norm(X[J["nose"]] - X[J["tailBase"]]))


def test_the_new_actions_are_in_the_table_after_the_old_ones():
    assert G.ACTIONS[-len(NEW):] == NEW                     # appended: the old actions keep their positions (seeds)
    for a in NEW:
        assert G.ActionSpec(a).validate().action == a


@pytest.mark.parametrize("dog_name", DOGS)
def test_plausible(dogs, clips, dog_name):
    dog = dogs[dog_name]
    leg = float(dog.neutral_joints[[J["lLeg"], J["rLeg"]], 1].mean())
    lim = rotation_limits()
    rigid = [j for j in range(1, NUM_JOINTS) if j not in TRANSLATING_JOINTS]
    for a in NEW:
        m, props = clips[(a, dog_name)]
        joints = m.joints()
        assert m.num_frames == int(SECONDS * FPS) and np.isfinite(joints).all(), a
        # bones keep the dog's lengths; only the shoulder blades slide (a translation DOF), and not far
        bones = np.linalg.norm(joints[:, 1:] - joints[:, PARENTS[1:]], axis=-1)
        own = np.linalg.norm(dog.offsets[1:], axis=1)
        assert np.abs(bones - own)[:, [j - 1 for j in rigid]].max() < 1e-6, a
        assert np.linalg.norm(m.translations[:, [J["lShoulder"], J["rShoulder"]]], axis=-1).max() < 0.25 * leg, a
        assert joints[..., 1].min() > -0.02, a                                        # nothing 2 cm below the floor
        delta = quat_multiply(dog.neutral_quats[None] * [1, -1, -1, -1], m.quats)
        omega = quat_to_axis_angle(delta)[:, 1:]
        over = (np.maximum(omega - lim[1:, :, 1], 0) + np.maximum(lim[1:, :, 0] - omega, 0)) * dof_mask()[1:]
        assert over.max() < np.radians(15), a                                         # the IK's soft limits
        # left legs stay left of right legs, in the trunk's own frame
        toes = joints[:, [J["lFinger"], J["rFinger"], J["lToe"], J["rToe"]]]
        local = np.einsum("fji,fkj->fki", _axes(m), toes - joints[:, :1])
        assert (local[:, 0, 0] > local[:, 1, 0]).all() and (local[:, 2, 0] > local[:, 3, 0]).all(), a


@pytest.mark.parametrize("dog_name", DOGS)
def test_lying_flesh_rests_on_the_floor(dogs, clips, dog_name):
    dog = dogs[dog_name]
    for a in ("lie_side", "curl_up", "roll_over"):
        m, _ = clips[(a, dog_name)]
        lowest = dog.pose(m.quats, m.root_pos, m.translations)[..., 1].min(1)
        assert np.abs(lowest).max() < 1e-6, a                                         # touching, not sunk or floating


@pytest.mark.parametrize("dog_name", DOGS)
def test_each_pose_family_at_its_key_moment(dogs, clips, dog_name):
    dog = dogs[dog_name]
    X = dog.neutral_joints
    leg = float(X[[J["lLeg"], J["rLeg"]], 1].mean())
    length = _length(dog)
    got = {a: clips[(a, dog_name)][0] for a in NEW}
    joints = {a: m.joints() for a, m in got.items()}

    # lying on a side: the trunk's left-right axis points (nearly) straight up or down
    k = _frames(got["lie_side"], 0.45, 1.0)
    assert np.abs(_axes(got["lie_side"])[k, 1, 0]).min() > 0.8

    # curled up: the nose within 0.35 lengths of the tail base
    j, k = joints["curl_up"], _frames(got["curl_up"], 0.6, 1.0)
    assert np.linalg.norm(j[k, J["nose"]] - j[k, J["tailBase"]], axis=-1).max() < 0.35 * length

    # rolling over: on its back at mid-roll (the trunk's up axis points down), on a side at either end
    ax = _axes(got["roll_over"])
    assert ax[_frames(got["roll_over"], 0.5, 0.5), 1, 1].max() < -0.7
    assert np.abs(ax[[0, -1], 1, 0]).min() > 0.8

    # play bow: forearms on the floor, the hips high: 1.5 times the shoulder joints (lArm: the top of the
    # humerus; lShoulder is the top of the shoulder blade, at the withers), above the withers
    height = lambda j, k, names: j[k][:, [J[n] for n in names], 1].mean(1)
    j, k = joints["play_bow"], _frames(got["play_bow"], 0.42, 0.62)
    hips = height(j, k, ("lLeg", "rLeg"))
    assert (hips > 1.5 * height(j, k, ("lArm", "rArm"))).all()
    assert (hips > 1.1 * height(j, k, ("lShoulder", "rShoulder"))).all()
    assert j[k][:, [J["lForearm"], J["rForearm"], J["lWrist"], J["rWrist"]], 1].max() < 0.25 * leg

    # forward stretch: the front paws far ahead of the shoulders, hips high
    j, k = joints["stretch_forward"], _frames(got["stretch_forward"], 0.55, 1.0)
    reach = j[k][:, [J["lFinger"], J["rFinger"]], 2].mean(1) - j[k][:, [J["lShoulder"], J["rShoulder"]], 2].mean(1)
    assert (reach > 0.6 * np.linalg.norm(X[J["lFinger"]] - X[J["lShoulder"]])).all()
    assert (height(j, k, ("lLeg", "rLeg")) > 1.5 * height(j, k, ("lArm", "rArm"))).all()

    # back stretch: the hind toes far behind the hips, the hips lowered
    j, k = joints["stretch_back"], _frames(got["stretch_back"], 0.55, 1.0)
    behind = j[k][:, [J["lLeg"], J["rLeg"]], 2].mean(1) - j[k][:, [J["lToe"], J["rToe"]], 2].mean(1)
    assert (behind > 0.4 * leg).all() and (j[k, 0, 1] < 0.85 * X[0, 1]).all()

    # rearing up: the back pitched up more than 40 degrees, front paws off the floor
    j, k = joints["rear_up"], _frames(got["rear_up"], 0.4, 0.7)
    back = j[k, J["spine02"]] - j[k, J["root"]]
    assert (np.degrees(np.arctan2(back[:, 1], np.hypot(back[:, 0], back[:, 2]))) > 40).all()
    assert j[k][:, [J["lFinger"], J["rFinger"]], 1].min() > 0.15 * leg

    # sitting down and getting up: the hips low in the middle, standing again at the end
    j = joints["sit_stand"]
    assert j[_frames(got["sit_stand"], 0.4, 0.5), 0, 1].max() < 0.8 * X[0, 1]
    assert j[-1, 0, 1] > 0.9 * X[0, 1]

    # scratching: a hind paw up by the head
    j, k = joints["scratch"], _frames(got["scratch"], 0.5, 0.65)
    paw_to_head = np.linalg.norm(j[k][:, [J["lToe"], J["rToe"]]] - j[k][:, None, J["head"]], axis=-1).min(1)
    assert paw_to_head.max() < 0.4 * length

    # sharp turn: facing back the way it came, well away from where it turned
    ax = _axes(got["turn_sharp"])
    assert ax[0, :, 2] @ ax[-1, :, 2] < -0.8
    j = joints["turn_sharp"]
    assert abs(j[-1, 0, 2] - j[:, 0, 2].max()) > 2 * leg                               # it came back


def test_the_seed_varies_the_pose(dogs):
    dog = dogs["chihuahua"]
    a = G.generate(dog, G.ActionSpec("lie_side", seconds=1.0, fps=4, seed=0))[0].joints()
    b = G.generate(dog, G.ActionSpec("lie_side", seconds=1.0, fps=4, seed=0))[0].joints()
    c = [G.generate(dog, G.ActionSpec("lie_side", seconds=1.0, fps=4, seed=s))[0].joints() for s in (1, 2, 3)]
    assert np.array_equal(a, b)                                                        # a seed is a motion
    assert max(np.abs(x - a).max() for x in c) > 0.01                                 # other seeds, other motions


@pytest.mark.parametrize("dog_name", DOGS)
def test_gallop_gathers_extends_and_flies(dogs, dog_name):
    # at 60 fps: a chihuahua gallops about 4 strides a second, which 6 fps would alias
    dog = dogs[dog_name]
    X, feet = dog.neutral_joints, [J[f] for f in G.FEET]
    leg = float(X[[J["lLeg"], J["rLeg"]], 1].mean())
    stance = X[J["lFinger"], 2] - X[J["lToe"], 2]                  # fore to hind paws along the body, standing
    m, _ = G.generate(dog, G.ActionSpec("gallop", seconds=1.0, seed=1))
    j = m.joints()
    along = np.einsum("fi,fki->fk", _axes(m)[:, :, 2], j[:, feet])
    spread = along.max(1) - along.min(1)
    assert spread.min() < 0.6 * stance                              # gathered: the hind paws up by the fore
    assert spread.max() > stance + leg                              # extended: fore and hind reaching apart
    assert ((j[:, feet, 1] - X[feet, 1]).min(1) > 0.03 * leg).any()     # every paw off the ground at once
    trot = G.generate(dog, G.ActionSpec("trot", seconds=1.0, seed=1))[0].joints()
    assert j[-1, 0, 2] - j[0, 0, 2] > 1.5 * (trot[-1, 0, 2] - trot[0, 0, 2])


def test_sharp_turn_steps_without_skating(dogs):
    from rgbddog.motion.retarget import TOES, contacts, foot_skating
    m, _ = G.generate(dogs["chihuahua"], G.ActionSpec("turn_sharp", seconds=1.5, seed=2))
    toes = m.joints()[:, list(TOES)]
    assert foot_skating(toes, contacts(toes, 60)) < 2.0
