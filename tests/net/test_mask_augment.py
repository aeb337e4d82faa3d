"""The mask-imperfection augmentation (net.train.degrade_masks) on a synthetic crop: a slanted plate (the
"dog") standing on the floor y = 0, seen by a level Kinect-v2 camera 2.5 m away."""
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from rgbddog.camera import look_at
from rgbddog.body.skeleton import JOINT_INDEX, NUM_JOINTS
from rgbddog.errors import InputError
from rgbddog.segment.segmenter import grow_margin
from rgbddog.net.config import HourglassConfig, TrainConfig
from rgbddog.net.train import (MASK_DEGRADATIONS, CropGeometry, border_layers, crop_rays, degrade_masks,
                               floor_depth, height_above_floor, _nearest_bone)

S, B = 128, 16
MCFG = HourglassConfig.named("cpu_medium")          # relative coding over +-1 m
RANGE_M = MCFG.offset_range_mm / 1000.0
EYE_H = 0.297                                       # camera height (m): the plate's lowest row is ~2.5 mm up
INTR = (365.0, 365.0, 256.0, 212.0)


def scene(a: float = 1.0, batch: int = B):
    """(x, j, geom, depth_m, height_m) for `batch` copies of the plate at crop scale `a` (input pixels per
    full-image pixel): |x| <= 0.3 m, 0 <= height <= 0.4 m, depth 2.5 m +- 0.1 m across it."""
    R, t = look_at((0.0, EYE_H, 0.0), (0.0, EYE_H, 1.0))
    crop = torch.tensor([[a, 64 - a * 256, 64 - a * 226]] * batch, dtype=torch.float32)
    intr = torch.tensor([INTR] * batch)
    rays = crop_rays(crop, intr, S)
    depth = 2.5 + 0.1 * (torch.arange(S) - 64.0) / 64.0 * torch.ones(batch, S, S)
    pts = depth[..., None] * rays
    Rt, tt = torch.tensor(R, dtype=torch.float32).expand(batch, 3, 3), torch.tensor(t, dtype=torch.float32).expand(batch, 3)
    height = height_above_floor(pts, Rt, tt)
    plate = (pts[..., 0].abs() <= 0.3) & (height >= 0) & (height <= 0.4)
    x = torch.stack([torch.where(plate, (depth - 2.5) / RANGE_M, 0.0), plate.float()], 1)
    joints = torch.zeros(batch, NUM_JOINTS, 3)
    joints[:] = torch.tensor([0.0, 0.0, 6.0])             # every joint far behind the plate but the tail's
    tail = range(JOINT_INDEX["tail2"], NUM_JOINTS)
    for k, jt in enumerate(tail):                          # the tail along the plate's right side, at mid height
        joints[:, jt] = torch.tensor([0.1 + 0.03 * k, -(0.2 - EYE_H), 2.5])
    j = torch.full((batch, NUM_JOINTS, 3), 64.0)
    geom = CropGeometry(crop, intr, torch.full((batch,), 2.5), joints, plate, Rt, tt)
    return x, j, geom, depth, height


def run(kind, a=1.0, seed=0, batch=B, p=1.0):
    x, j, geom, depth, height = scene(a, batch)
    xd, jd = degrade_masks(x, j, geom, torch.Generator().manual_seed(seed), p, MCFG, {kind: 1.0})
    return x, j, geom, depth, height, xd, jd


def test_shapes_zeroed_depth_and_determinism():
    x, j, geom, *_ = scene()
    out = [degrade_masks(x, j, geom, torch.Generator().manual_seed(s), 1.0, MCFG) for s in (3, 3, 4)]
    (xa, ja), (xb, jb), (xc, _) = out
    assert xa.shape == x.shape and ja.shape == j.shape and xa.dtype == x.dtype
    assert torch.equal(xa, xb) and torch.equal(ja, jb) and not torch.equal(xa, xc)
    assert (xa[:, 0][xa[:, 1] == 0] == 0).all()               # no depth where there is no mask
    assert set(torch.unique(xa[:, 1]).tolist()) <= {0.0, 1.0}
    assert torch.equal(x, scene()[0])                           # the inputs are not changed in place
    # p = 0: nothing changes, whatever the chances
    x0, j0 = degrade_masks(x, j, geom, torch.Generator().manual_seed(3), 0.0, MCFG)
    assert torch.equal(x0, x) and torch.equal(j0, j)


def test_erosion_takes_border_pixels_scaled_by_the_crop():
    for a, full_layers, max_layer in ((1.0, 1, 2), (2.0, 2, 4), (0.5, 0, 1)):
        x, _, geom, _, _, xd, _ = run("erode", a)
        valid, kept = x[:, 1] > 0, xd[:, 1] > 0
        assert not (kept & ~valid).any()
        layer = border_layers(valid)
        removed = valid & ~kept
        assert (layer[removed] <= max_layer).all(), a           # 1-2 full-image pixels = 1-2 a crop pixels
        assert not (kept & (layer >= 1) & (layer <= full_layers)).any(), a
        if a == 0.5:                                            # under a crop pixel: part of the border
            share = removed.sum() / (layer == 1).sum()
            assert 0.5 < share < 0.95, share


def test_dilation_adds_floor_round_the_dog():
    x, _, geom, _, _, xd, _ = run("dilate")
    valid, new = x[:, 1] > 0, xd[:, 1] > 0
    added = new & ~valid
    assert not (valid & ~new).any() and added.any()
    assert (border_layers(~valid)[added] <= 2).all()
    # an added pixel is a floor reading: its point lies on the floor, to sensor noise (~6 mm at 3 m)
    rays = crop_rays(geom.crop, geom.intrinsics, S)
    ref = _new_ref(x, xd, geom)
    depth = ref[:, None, None] + xd[:, 0] * RANGE_M
    h = height_above_floor(depth[..., None] * rays, geom.R, geom.t)
    # the coding clips depth at +-1 m from the median; next to the dog a floor pixel may be a mixed pixel
    # (between the dog's depth and the floor's, as render.noise makes them)
    apart = added & (xd[:, 0].abs() < 1) & (border_layers(~valid) >= 2)
    assert apart.any() and (h[apart].abs() < 0.03).all()
    mixed = added & (xd[:, 0].abs() < 1) & (h.abs() > 0.03)
    fl = floor_depth(rays, geom.R, geom.t)
    assert mixed.any() and (border_layers(~valid)[mixed] == 1).all()
    assert (depth[mixed] > 2.39).all() and (depth[mixed] < fl[mixed] + 0.03).all()    # between dog and floor
    # none above the horizon, where the ray meets no floor
    assert (floor_depth(rays, geom.R, geom.t)[added] > 0).all()


def _new_ref(x, xd, geom):
    """The reference depth degrade_masks used, from the joints' shift... here from the kept pixels' codes."""
    both = (x[:, 1] > 0) & (xd[:, 1] > 0)
    shift = torch.stack([((xd[b, 0] - x[b, 0])[both[b]]).median() for b in range(len(x))])
    return geom.ref_depth - shift * RANGE_M


def test_the_reference_depth_and_the_joints_follow_the_degraded_mask():
    x, j, geom, depth, _, xd, jd = run("floor_strip")
    both = (x[:, 1] > 0) & (xd[:, 1] > 0)
    ref = geom.ref_depth - (jd[..., 2] - j[..., 2])[:, 0] / ((S - 1) / 2) * RANGE_M
    assert (jd[..., 2] - j[..., 2]).abs().max() > 0            # the floor in front moved the median nearer
    for b in range(B):
        d = ref[b] + xd[b, 0] * RANGE_M
        assert torch.allclose(d[both[b]], depth[b][both[b]], atol=1e-4)     # kept readings keep their depth
        assert abs(float(d[xd[b, 1] > 0].double().median()) - float(ref[b])) < 2e-3


def test_paw_pixels_near_the_floor_are_removed():
    x, _, geom, depth, height, xd, _ = run("paws_on_floor")
    valid, kept = x[:, 1] > 0, xd[:, 1] > 0
    removed = valid & ~kept
    margin = torch.from_numpy(grow_margin(depth.numpy())).float()      # what the segmenter leaves with the floor
    assert removed.any() and not (kept & ~valid).any()
    assert (height[removed] < 2.0 * margin[removed]).all()         # m is 0.5..2 grow margins
    assert not (kept & valid & (height < 0.5 * margin)).any()


def test_a_tail_tip_is_removed_and_nothing_far_from_it():
    x, _, geom, depth, _, xd, _ = run("part_tip", batch=32)
    valid, kept = x[:, 1] > 0, xd[:, 1] > 0
    removed = valid & ~kept
    assert removed.any() and not (kept & ~valid).any()
    rays = crop_rays(geom.crop, geom.intrinsics, S)
    b, i, k = torch.nonzero(removed, as_tuple=True)
    pts = depth[b, i, k][:, None] * rays[b, i, k]
    _, dist = _nearest_bone(pts, geom.joints_cam[b])
    assert (dist < 0.05).all()
    # samples that drew a leg lose nothing (the legs are far behind the plate)
    assert (removed.flatten(1).sum(1) == 0).any()


def test_nearest_bone_labels_points():
    joints = torch.zeros(1, NUM_JOINTS, 3)
    joints[0, JOINT_INDEX["tail3"]] = torch.tensor([1.0, 0.0, 0.0])
    pts = torch.tensor([[0.5, 0.01, 0.0], [3.0, 0.0, 0.0]])
    bone, dist = _nearest_bone(pts, joints.expand(2, -1, -1))
    assert bone[0] == JOINT_INDEX["tail3"] and abs(float(dist[0]) - 0.01) < 1e-6
    assert abs(float(dist[1]) - 2.0) < 1e-6


def test_holes_are_small_discs_inside_the_dog():
    from scipy import ndimage
    x, _, geom, _, _, xd, _ = run("holes", a=1.0)
    valid, kept = x[:, 1] > 0, xd[:, 1] > 0
    removed = (valid & ~kept).numpy()
    assert removed.any() and not (kept & ~valid).any()
    for b in range(B):
        lab, n = ndimage.label(removed[b])
        assert n <= 4
        for sl in ndimage.find_objects(lab):
            assert all(s.stop - s.start <= 7 for s in sl)           # radius <= 3 full-image = crop pixels


def test_floor_strip_is_floor_next_to_the_paws():
    x, _, geom, _, height, xd, _ = run("floor_strip")
    valid, new = x[:, 1] > 0, xd[:, 1] > 0
    added = new & ~valid
    assert added.any() and not (valid & ~new).any()
    contact = valid & (height < 0.05)
    assert (border_layers(~contact)[added] <= 3).all()             # <= 3 full-image pixels from a paw
    assert not (added & geom.mask).any()
    rays = crop_rays(geom.crop, geom.intrinsics, S)
    assert (floor_depth(rays, geom.R, geom.t)[added] > 0).all()


def test_without_a_floor_the_floor_degradations_are_skipped():
    x, j, geom, *_ = scene()
    no_floor = replace(geom, R=None, t=None, mask=None)
    for kind in ("dilate", "paws_on_floor", "floor_strip"):
        xd, jd = degrade_masks(x, j, no_floor, torch.Generator().manual_seed(0), 1.0, MCFG, {kind: 1.0})
        assert torch.equal(xd, x) and torch.equal(jd, j)
    xd, _ = degrade_masks(x, j, no_floor, torch.Generator().manual_seed(0), 1.0, MCFG, {"erode": 1.0})
    assert not torch.equal(xd, x)


def test_paper_coding_one_channel():
    mcfg = HourglassConfig.named("paper")
    x, j, geom, depth, _ = scene()
    x1 = torch.where(x[:, 1:] > 0, depth[:, None] / 8.0, 0.0)
    xd, jd = degrade_masks(x1, j, geom, torch.Generator().manual_seed(0), 1.0, mcfg)
    assert xd.shape == x1.shape and torch.equal(jd, j)
    kept = (x1[:, 0] > 0) & (xd[:, 0] > 0)
    assert torch.allclose(xd[:, 0][kept], x1[:, 0][kept])


def test_every_degradation_has_a_chance_and_the_option_is_validated(tmp_path):
    assert set(MASK_DEGRADATIONS) == {"erode", "dilate", "holes", "paws_on_floor", "part_tip", "floor_strip"}
    assert all(0 < c <= 1 for c in MASK_DEGRADATIONS.values())
    assert TrainConfig(data="d", out="o").mask_augment == 0.0
    for bad in (-0.1, 1.5, math.nan):
        with pytest.raises(InputError, match="--mask-augment") as e:
            TrainConfig(data=str(tmp_path), out=str(tmp_path / "run"), mask_augment=bad).validate()
        assert "\n" not in str(e.value)
    TrainConfig(data=str(tmp_path), out=str(tmp_path / "run"), mask_augment=0.5).validate()


def test_training_with_mask_augmentation_resumes_exactly(tmp_path):
    from rgbddog.data.dataset import DatasetConfig, generate_dataset
    from rgbddog.net.model import load_model
    from rgbddog.net.train import train
    data = tmp_path / "ds"
    cfg = DatasetConfig(dogs=("beagle",), actions=("walk", "sit"), seconds=0.5, frame_step=10, cameras=3,
                        mirror=False, noise="kinect_v2", crop_size=128).validate()
    generate_dataset(cfg, data, list(range(len(cfg.units()))))
    base = dict(data=str(data), steps=4, batch_size=4, eval_every=4, val_every_kth_shard=2, val_samples=4,
                warmup_steps=1, mask_augment=1.0)
    train(TrainConfig(out=str(tmp_path / "a"), **base), log=lambda s: None)
    train(TrainConfig(out=str(tmp_path / "b"), **(base | {"stop_at_step": 2})), log=lambda s: None)
    train(TrainConfig(out=str(tmp_path / "b"), **base), log=lambda s: None)
    a, b = (load_model(tmp_path / r / "model.safetensors").state_dict() for r in "ab")
    assert all(torch.allclose(a[k].float(), b[k].float(), atol=1e-5) for k in a)
