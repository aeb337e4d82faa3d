"""Plausibility checks, the refinement guard and the blend: wrong-looking frames are flagged with a
reason, never passed off as confident (issue 16)."""
import numpy as np
import pytest

import rgbddog
from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset
from rgbddog.camera import KINECT_V2
from rgbddog.io.recording import read_recording
from rgbddog.pipeline.checks import depth_reasons, joint_checks, size_reason, touches_edge
from rgbddog.refine.sequence import blend_with_network, choose_dog, far_from_network, size_matched_preset
from rgbddog.shipped import shape_model_path


def _square(h=424, w=512, box=(200, 260, 150, 230)):
    m = np.zeros((h, w), bool)
    m[box[0]:box[1], box[2]:box[3]] = True
    return m


def test_depth_reasons():
    mask = _square()
    assert depth_reasons(np.full(mask.shape, 2.5), mask) == []
    assert "10.00 m away" in depth_reasons(np.full(mask.shape, 10.0), mask)[0]            # 4x the unit
    assert "65.53 m away" in depth_reasons(np.full(mask.shape, 65.535), mask)[0]          # a saturated sensor
    holes = np.zeros(mask.shape)
    holes[200:203, 150:230] = 0.3                                                        # 240 of 4800 pixels
    assert "only 240 of 4800 dog pixels have depth" in depth_reasons(holes, mask)[0]


def test_edge_and_size():
    assert not touches_edge(_square()) and touches_edge(_square(box=(300, 424, 100, 200)))
    beagle = make_dog(preset("beagle")).bone_lengths
    assert size_reason(beagle) == "" and "9.50 m" in size_reason(beagle * 9.5 / beagle.sum())


def test_joint_checks_flag_truncation_and_nan():
    j = np.zeros((2, 43, 3))
    j[..., 2] = 2.5
    j[1, 0] = np.nan
    uv = np.full((2, 43, 2), 100.0)
    uv[0, :5, 0] = -30.0                                      # 5 joints left of the image
    truncated = np.array([touches_edge(_square(box=(100, 200, 0, 90))), touches_edge(_square())])
    reasons = joint_checks(KINECT_V2, [[], []], truncated, j, uv)
    assert reasons[0] == ["truncated: the dog touches the image edge (5 joints outside the image)"]
    assert reasons[1] == ["non-finite joints"]


def test_guard_and_blend():
    dog = make_dog(preset("beagle"))
    size = dog.bone_lengths.sum()
    loss = np.full(20, 0.01 * size)
    loss[7] = 0.08 * size                                     # 8x the sequence's usual: lost the network
    loss[9] = np.nan                                          # not fitted
    assert np.flatnonzero(far_from_network(loss, dog)).tolist() == [7]
    assert far_from_network(np.full(5, 0.12 * size), dog).all()      # a whole sequence far off
    assert not far_from_network(np.full(5, np.nan), dog).any()
    fit = np.zeros((1, 43, 3))
    net = fit.copy()
    net[0, 0] = [0.005, 0, 0]                                 # agrees: the network's
    net[0, 1] = [0.5, 0, 0]                                   # an outlier: the fit's
    out = blend_with_network(fit, net, dog)
    assert np.allclose(out[0, 0], net[0, 0], atol=2e-4) and np.allclose(out[0, 1], 0, atol=1e-9)
    assert blend_with_network(fit, net, dog, tau=0) is fit


def test_too_few_visible_frames_use_a_size_matched_preset():
    corgi = make_dog(preset("corgi"))
    joints = np.repeat(corgi.neutral_joints[None], 4, 0)
    usable = np.array([True, False, False, False])
    dog, coeffs, note = choose_dog("estimate", joints, shape_model_path(), usable)
    assert coeffs is None and "fewer than 3" in note and dog.name == size_matched_preset(joints).name
    assert abs(dog.bone_lengths.sum() - corgi.bone_lengths.sum()) < 0.15
    _, coeffs, note = choose_dog("estimate", joints, shape_model_path(), np.ones(4, bool))
    assert coeffs is not None and note == ""


def test_predict_flags_what_it_cannot_trust(recording):
    rec = read_recording(recording)
    depth = rec.depth_mm.copy()
    masks = rec.masks.copy()
    holes = masks[2] & (np.arange(masks[2].size).reshape(masks[2].shape) % 10 > 0)
    depth[2] = np.where(holes, 0, depth[2])                   # 90% of the dog's depth erased
    masks[5, :, :3] = masks[5].any(1)[:, None]                 # a mask reaching the image's left edge
    pred = rgbddog.predict(depth, rec.cam, masks, refine="none", flip=False, scales=(1.0,))
    assert pred.flagged.tolist() == [k in (2, 5) for k in range(8)] and not pred.skipped
    assert "dog pixels have depth" in pred.flag_reasons[2] and "truncated" in pred.flag_reasons[5]
    masks[6] = False
    masks[6, 200, 300] = True                                 # the dog erased, one pixel left of its mask
    pred = rgbddog.predict(depth, rec.cam, masks, refine="none", flip=False, scales=(1.0,))
    assert dict(pred.skipped)[6].startswith("mask of 1 pixels: too small") and 6 not in pred.frames
    far = rgbddog.predict(rec.depth_mm * 4, rec.cam, rec.masks, refine="none", flip=False, scales=(1.0,))
    assert far.flagged.all() and "--depth-scale" in far.flag_reasons[0]
