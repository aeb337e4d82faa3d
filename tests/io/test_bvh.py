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


# ---------------------------------------------------------------- standard BVH semantics (issue 17)

def _axis_matrix(axis: str, deg: np.ndarray) -> np.ndarray:
    """(F,) degrees -> (F, 3, 3) rotation about one axis."""
    a = np.radians(deg)
    c, s, one, zero = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    rows = {"X": [[one, zero, zero], [zero, c, -s], [zero, s, c]],
            "Y": [[c, zero, s], [zero, one, zero], [-s, zero, c]],
            "Z": [[c, -s, zero], [s, c, zero], [zero, zero, one]]}[axis]
    return np.moveaxis(np.array(rows), -1, 0)


def _evaluate_bvh(text: str) -> dict[str, np.ndarray]:
    """An independent minimal BVH evaluator with the standard semantics: a joint's local translation is
    its position channels if it has them, else its OFFSET; rotations compose in the file's channel order
    (R = R1 @ R2 @ R3). -> joint name: (F, 3) world positions."""
    lines = [ln.split() for ln in text.splitlines() if ln.strip()]
    m = next(i for i, ln in enumerate(lines) if ln[0] == "MOTION")
    values = np.array([[float(x) for x in ln] for ln in lines[m + 3:]])
    joints, stack, col, end_site = [], [], 0, False
    for ln in lines[1:m]:
        if ln[0] in ("ROOT", "JOINT"):
            joints.append({"name": ln[1], "parent": stack[-1] if stack else None})
        elif ln[0] == "End":
            end_site = True
        elif ln[0] == "{" and not end_site:
            stack.append(len(joints) - 1)
        elif ln[0] == "}":
            if end_site:
                end_site = False
            else:
                stack.pop()
        elif ln[0] == "OFFSET" and not end_site:
            joints[-1]["offset"] = np.array([float(x) for x in ln[1:4]])
        elif ln[0] == "CHANNELS":
            joints[-1]["channels"] = [(ch, col + k) for k, ch in enumerate(ln[2:])]
            col += len(ln) - 2
    F = len(values)
    world = {}
    for jt in joints:
        t = np.tile(jt["offset"], (F, 1))
        if any(ch.endswith("position") for ch, _ in jt["channels"]):
            t = np.zeros((F, 3))
        R = np.tile(np.eye(3), (F, 1, 1))
        for ch, c in jt["channels"]:
            if ch.endswith("position"):
                t[:, "XYZ".index(ch[0])] = values[:, c]
            else:
                R = R @ _axis_matrix(ch[0], values[:, c])
        if jt["parent"] is None:
            jt["R"], jt["p"] = R, t
        else:
            par = joints[jt["parent"]]
            jt["R"], jt["p"] = par["R"] @ R, par["p"] + np.einsum("fij,fj->fi", par["R"], t)
        world[jt["name"]] = jt["p"]
    return world


@pytest.mark.parametrize("order", ["ZXY", "XYZ"])
def test_an_independent_standard_reader_sees_our_joints(dogs, order):
    """What Blender-like importers read (position channels = the full local translation) is our FK."""
    from rgbddog.body.skeleton import JOINT_NAMES
    from rgbddog.io.bvh import bvh_text
    m = _motion(dogs["beagle"], seed=3)
    world = _evaluate_bvh(bvh_text(m, order))
    theirs = np.stack([world[n] for n in JOINT_NAMES], 1)
    assert np.abs(theirs - m.joints()).max() < 1e-6


def test_bundled_sample_is_in_the_standard_form(dogs):
    """samples/corgi_walk03.bvh was rewritten when position channels became the full local translation:
    a standard evaluator of the file puts
    its shoulders and ear bases where our reader does (the old form would put them centimetres away)."""
    from pathlib import Path
    sample = read_bvh(Path(__file__).resolve().parents[2] / "samples" / "corgi_walk03.bvh")
    assert np.abs(sample.translations).max() < 0.05
    text = (Path(__file__).resolve().parents[2] / "samples" / "corgi_walk03.bvh").read_text()
    from rgbddog.body.skeleton import JOINT_INDEX
    for name in ("lEarInner", "rShoulder"):
        assert np.abs(_evaluate_bvh(text)[name] - sample.joints()[:, JOINT_INDEX[name]]).max() < 1e-6, name


def test_files_without_joint_position_channels_sit_at_their_offsets(tmp_path, dogs):
    from rgbddog.io.bvh import bvh_text, parse_bvh
    m = _motion(dogs["beagle"], seed=5)
    m = Motion(m.offsets, m.quats, m.root_pos, np.zeros_like(m.translations), m.frame_time)
    text = bvh_text(m)
    joints, values, _ = parse_bvh(text)
    drop, col = [], 0                               # columns of the non-root position channels
    for k, jt in enumerate(joints):
        drop += [col + i for i, ch in enumerate(jt.channels) if k > 0 and ch.endswith("position")]
        col += len(jt.channels)
    head, motion = text.split("MOTION\n")
    first = head.index("CHANNELS 6") + 1
    head = head[:first] + head[first:].replace("CHANNELS 6 Xposition Yposition Zposition", "CHANNELS 3")
    rows = motion.splitlines()
    kept = [" ".join(v for i, v in enumerate(r.split()) if i not in drop) for r in rows[2:]]
    (tmp_path / "rot.bvh").write_text(head + "MOTION\n" + "\n".join(rows[:2] + kept) + "\n")
    assert np.abs(read_bvh(tmp_path / "rot.bvh").joints() - m.joints()).max() < 1e-6
