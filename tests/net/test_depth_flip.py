"""The depth-order flip (net.train.flip_depth_order) on a synthetic crop: a beagle's standing skeleton
seen end-on (walking away from the camera), readings placed on its bones and in front of them."""
import numpy as np
import pytest
import torch

from rgbddog.body.dog import make_dog
from rgbddog.body.kinematics import rest_joints
from rgbddog.body.params import preset
from rgbddog.body.skeleton import JOINT_INDEX, MIRROR, NUM_JOINTS, PARENTS
from rgbddog.errors import InputError
from rgbddog.net.config import TrainConfig
from rgbddog.net.train import flip_depth_order

S = 128
TOP, HALF = S - 1, (S - 1) / 2
RANGE_M = 1.0            # cpu_medium's offset range
MPP = 0.008              # metres per input pixel


def end_on_sample(offset_m: float = 0.0, side: bool = False):
    """(x (1, 2, S, S), j (1, 43, 3), bone_rel (S, S)): the skeleton facing away (+z; `side`: facing +x, a
    little turned, seen from its left), readings sampled along
    every bone `offset_m` nearer the camera than the bone (the nearest per pixel, as a camera sees it);
    joints coded as net.train codes them; bone_rel: the depth (m) of the bone point each reading lies on
    (nan: no reading)."""
    joints = rest_joints(make_dog(preset("beagle")).offsets)          # y up, the dog along +z
    joints = joints - joints.mean(0)
    if side:
        a = np.radians(70.0)
        joints = joints @ np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    cam = np.stack([joints[:, 0], -joints[:, 1], joints[:, 2]], 1)     # OpenCV: y down, facing away
    j = np.stack([cam[:, 0] / MPP + S / 2, cam[:, 1] / MPP + S / 2, cam[:, 2] / RANGE_M * HALF + HALF], 1)
    x = np.zeros((2, S, S), np.float32)
    bone_rel = np.full((S, S), np.inf)
    for k in range(1, NUM_JOINTS):
        for s in np.linspace(0, 1, 12):
            p = cam[PARENTS[k]] + s * (cam[k] - cam[PARENTS[k]])
            u, v = int(round(p[0] / MPP + S / 2)), int(round(p[1] / MPP + S / 2))
            bone_rel[v, u] = min(bone_rel[v, u], p[2])
    seen = np.isfinite(bone_rel)
    x[0][seen], x[1][seen] = (bone_rel[seen] - offset_m) / RANGE_M, 1.0
    bone_rel[~seen] = np.nan
    return torch.from_numpy(x)[None], torch.from_numpy(j.astype(np.float32))[None], bone_rel


def test_off_leaves_the_sample_alone():
    x, j, _ = end_on_sample()
    xf, jf = flip_depth_order(x, j, torch.tensor([False]), torch.tensor([MPP]), 1000.0)
    assert torch.equal(xf, x) and torch.equal(jf, j)


def test_the_outline_is_kept_and_the_readings_recentred():
    x, j, bone_rel = end_on_sample(offset_m=0.02)
    seen = np.isfinite(bone_rel)
    xf, _ = flip_depth_order(x, j, torch.tensor([True]), torch.tensor([MPP]), 1000.0)
    assert torch.equal(xf[0, 1], x[0, 1])                              # the same pixels, the mask unchanged
    assert torch.all(xf[0, 0][~torch.from_numpy(seen)] == 0)
    assert abs(float(xf[0, 0][torch.from_numpy(seen)].median())) < 1e-6


def test_head_and_hips_trade_depths_and_left_and_right_swap():
    x, j, _ = end_on_sample()
    xf, jf = flip_depth_order(x, j, torch.tensor([True]), torch.tensor([MPP]), 1000.0)
    head, hips = JOINT_INDEX["head"], JOINT_INDEX["root"]
    # facing away the head is farther than the hips; flipped, nearer
    assert j[0, head, 2] > j[0, hips, 2] and jf[0, head, 2] < jf[0, hips, 2]
    # the image positions stay; each side's joint now carries its mirror's label
    assert torch.allclose(jf[0, :, :2], j[0, torch.as_tensor(MIRROR), :2])


@pytest.mark.parametrize("offset_m, side", [(0.0, False), (0.0, True), (0.03, True)])
def test_readings_keep_their_offset_from_the_flipped_bones(offset_m, side):
    """A reading on a bone (or 3 cm in front of it) is on (3 cm in front of) the same bone, flipped: the
    inputs and the targets describe one body. (Not end-on with an offset: there the bones lie behind one
    another and a reading 3 cm off its bone is about as near to others.)"""
    x, j, bone_rel = end_on_sample(offset_m, side)
    xf, jf = flip_depth_order(x, j, torch.tensor([True]), torch.tensor([MPP]), 1000.0)
    # the re-centring shift, from any joint (each one's depth is mirrored, then shifted, then relabelled)
    shift = (TOP - j[0, 0, 2] - jf[0, MIRROR[0], 2]) / HALF * RANGE_M
    assert torch.allclose((TOP - j[0, :, 2] - jf[0, torch.as_tensor(MIRROR), 2]) / HALF * RANGE_M, shift, atol=1e-5)
    seen = np.isfinite(bone_rel)
    offset_after = xf[0, 0].numpy()[seen] * RANGE_M - (-bone_rel[seen] - float(shift))
    # bones within a few cm of a reading are blended (FLIP_BLEND_M): a smooth field, not an exact one, a
    # few cm off where bones part (shoulders, hips); a wrong sign or scale would be tenths of a metre off
    error = np.abs(offset_after - (-offset_m))
    assert np.median(error) < 0.02 and np.percentile(error, 90) < 0.06, np.percentile(error, [50, 90, 100])


@pytest.mark.parametrize("bad", [{"depth_flip": 1.5}, {"depth_flip": -0.1},
                                 {"depth_flip": 0.5, "model": "cpu_medium_depth"}, {"depth_flip": 0.5, "model": "paper"}])
def test_bad_depth_flip_is_a_one_line_error(bad, tmp_path):
    with pytest.raises(InputError, match="--depth-flip") as e:
        TrainConfig(data=str(tmp_path), out=str(tmp_path / "run"), **bad).validate()
    assert "\n" not in str(e.value)
