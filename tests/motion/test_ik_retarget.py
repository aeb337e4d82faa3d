import numpy as np
import pytest

from rgbddog.body.rotations import axis_angle_to_quat, quat_multiply
from rgbddog.body.skeleton import JOINT_INDEX, NUM_JOINTS
from rgbddog.body.motion import Motion
from rgbddog.motion.ik import solve_ik
from rgbddog.motion.mocap import (MAPPED_OURS, MAPPED_SOURCE, MOCAP_JOINTS, MocapError, capture_dog,
                                  load_joint_positions)
from rgbddog.motion.retarget import retarget_capture


def _our_motion(dog, frames=40):
    """A smooth walking-like motion of our own skeleton: legs swing, spine and tail sway."""
    t = np.arange(frames) / 60.0
    aa = np.zeros((frames, NUM_JOINTS, 3))
    for name, amp, phase in (("lLeg", 0.35, 0.0), ("rLeg", 0.35, np.pi), ("lArm", 0.3, np.pi), ("rArm", 0.3, 0.0),
                             ("lForearm", 0.3, 0.5), ("rForearm", 0.3, 0.5 + np.pi),
                             ("lLowerLeg", 0.3, 0.3), ("rLowerLeg", 0.3, 0.3 + np.pi)):
        aa[:, JOINT_INDEX[name], 0] = amp * np.sin(2 * np.pi * 1.5 * t + phase) * (-1 if "Forearm" in name else 1)
    aa[:, JOINT_INDEX["tailBase"], 1] = 0.3 * np.sin(2 * np.pi * 2 * t)
    aa[:, JOINT_INDEX["spine01"], 1] = 0.1 * np.sin(2 * np.pi * 1.5 * t)
    quats = quat_multiply(dog.neutral_quats[None], axis_angle_to_quat(aa))
    quats[:, 0] = axis_angle_to_quat(np.stack([np.zeros(frames), 0.3 * t, np.zeros(frames)], -1))
    root = dog.offsets[0] + np.stack([0.05 * np.sin(t), 0.01 * np.sin(6 * t), 1.0 * t], -1)
    return Motion(dog.offsets, quats, root, np.zeros((frames, NUM_JOINTS, 3)), 1 / 60)


def _to_capture_layout(joints):
    """Sample our joints (F, 43, 3) into the 27-joint capture layout."""
    cap = np.zeros((len(joints), 27, 3))
    cap[:, MAPPED_SOURCE] = joints[:, MAPPED_OURS]
    cap[:, MOCAP_JOINTS.index("HipsSite")] = joints[:, 0]
    return cap


def test_ik_reaches_reachable_targets(dogs):
    dog = dogs["beagle"]
    m = _our_motion(dog, 20)
    res = solve_ik(dog.offsets, dog.neutral_quats, m.joints(), np.ones(NUM_JOINTS), floor=False)
    assert np.linalg.norm(res.joints - m.joints(), axis=-1).mean() < 2e-3
    assert np.allclose(np.linalg.norm(res.quats, axis=-1), 1)


def test_import_of_our_own_motion_recovers_the_joints(dogs, tmp_path):
    """Build a motion of our skeleton, sample it to the 27 joints, import it: joints back within 5 mm."""
    m = _our_motion(dogs["beagle"], 60)
    joints = m.joints()
    cap = _to_capture_layout(joints)
    path = tmp_path / "clip.txt"
    path.write_text("\n".join(",".join(f"{v:.6f}" for v in row) for row in cap.reshape(len(cap), -1)))
    positions = load_joint_positions(path)
    motion, report, dog = retarget_capture(positions)
    rec = motion.joints()
    err = np.linalg.norm(rec[:, MAPPED_OURS] - joints[:, MAPPED_OURS], axis=-1)
    assert err.mean() < 5e-3, err.mean()
    assert report.mean_mm < 5.0


def test_capture_dog_has_the_capture_bone_lengths(dogs):
    joints = _our_motion(dogs["great_dane"], 10).joints()
    cap = _to_capture_layout(joints)
    dog = capture_dog(cap)
    X = dog.neutral_joints
    for a, b in (("lArm", "lForearm"), ("lForearm", "lWrist"), ("lLeg", "lLowerLeg"), ("spine01", "spine02")):
        want = np.linalg.norm(joints[0, JOINT_INDEX[a]] - joints[0, JOINT_INDEX[b]])
        got = np.linalg.norm(X[JOINT_INDEX[a]] - X[JOINT_INDEX[b]])
        assert abs(want - got) < 1e-6, (a, b, want, got)


def test_retarget_to_another_dog_keeps_feet_planted_and_above_floor(dogs):
    m = _our_motion(dogs["beagle"], 60)
    cap = _to_capture_layout(m.joints())
    motion, report, dog = retarget_capture(cap, dogs["great_dane"])
    assert dog is dogs["great_dane"]
    assert report.penetration_mm < 5.0
    assert report.skating_mm < 3.0


@pytest.mark.parametrize("content,match", [
    ("", "0 frame"),
    ("1,2,3\n4,5,6\n", "expected 81"),
    ((",".join(["0.1"] * 80) + ",nan\n") * 3, "NaN"),
    ((",".join(["0.1"] * 80) + ",abc\n") * 3, "not a number"),
])
def test_bad_capture_files(tmp_path, content, match):
    (tmp_path / "bad.txt").write_text(content)
    with pytest.raises(MocapError, match=match):
        load_joint_positions(tmp_path / "bad.txt")
