import numpy as np
import pytest

from rgbddog.body.rotations import axis_angle_to_quat
from rgbddog.body.skeleton import TRANSLATING_JOINTS
from rgbddog.body.motion import Motion
from rgbddog.io.bvh import BvhError, neutral_motion, read_bvh, write_bvh


def _motion(dog, frames=6, seed=0):
    rng = np.random.default_rng(seed)
    q = axis_angle_to_quat(rng.normal(0, 0.5, (frames, 43, 3)))
    q[0] = dog.neutral_quats                       # frame 0: the neutral pose
    root = rng.normal(0, 1, (frames, 3))
    root[0] = dog.offsets[0]
    tr = np.zeros((frames, 43, 3))
    tr[1:, list(TRANSLATING_JOINTS)] = rng.normal(0, 0.02, (frames - 1, 4, 3))
    return Motion(dog.offsets, q, root, tr, 1 / 59.94)


@pytest.mark.parametrize("order", ["ZXY", "ZYX", "XYZ"])
def test_write_then_read_gives_the_same_joints(tmp_path, dogs, order):
    m = _motion(dogs["beagle"])
    write_bvh(tmp_path / "m.bvh", m, rotation_order=order)
    r = read_bvh(tmp_path / "m.bvh")
    assert np.abs(r.joints() - m.joints()).max() < 1e-6
    assert r.num_frames == m.num_frames and abs(r.frame_time - m.frame_time) < 1e-7


def test_neutral_bvh_is_the_exported_skeleton(tmp_path, dogs):
    dog = dogs["german_shepherd"]
    write_bvh(tmp_path / "n.bvh", neutral_motion(dog))
    assert np.abs(read_bvh(tmp_path / "n.bvh").joints()[0] - dog.neutral_joints).max() < 1e-6


def test_reads_another_dogs_offsets(tmp_path, dogs):
    """A file with the dataset's joint names but other rest offsets (another dog)."""
    m = _motion(dogs["great_dane"], seed=1)
    write_bvh(tmp_path / "dane.bvh", m)
    r = read_bvh(tmp_path / "dane.bvh")
    assert np.allclose(r.offsets[1:], dogs["great_dane"].offsets[1:], atol=1e-7)
    assert not np.allclose(r.offsets[1:], dogs["beagle"].offsets[1:], atol=1e-3)
    assert np.abs(r.joints() - m.joints()).max() < 1e-6


def test_centimetre_files_scale(tmp_path, dogs):
    m = _motion(dogs["beagle"])
    write_bvh(tmp_path / "m.bvh", m)
    text = (tmp_path / "m.bvh").read_text()
    r = read_bvh(tmp_path / "m.bvh", scale=0.5)
    assert np.allclose(r.joints(), m.joints() * 0.5, atol=1e-6)
    assert "End Site" in text and text.startswith("HIERARCHY")


@pytest.mark.parametrize("content,match", [
    ("", "HIERARCHY"),
    ("HIERARCHY\nROOT root\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n}\n"
     "MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0 0 0\n", "not the 43-joint"),
    ("HIERARCHY\nROOT root\n{\nOFFSET 0 0\n", "malformed|expected"),
])
def test_bad_files_raise_a_clear_error(tmp_path, content, match):
    (tmp_path / "bad.bvh").write_text(content)
    with pytest.raises(BvhError, match=match):
        read_bvh(tmp_path / "bad.bvh")


def test_truncated_motion_is_refused(tmp_path, dogs):
    write_bvh(tmp_path / "m.bvh", _motion(dogs["beagle"]))
    text = (tmp_path / "m.bvh").read_text().rsplit("\n", 3)[0]
    (tmp_path / "t.bvh").write_text(text)
    with pytest.raises(BvhError, match="MOTION has"):
        read_bvh(tmp_path / "t.bvh")
