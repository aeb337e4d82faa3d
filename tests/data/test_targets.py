import numpy as np
import pytest

from rgbddog.errors import InputError
from rgbddog.data.targets import (crop_image, crop_transform, denormalise_joints, depth_input, heatmaps,
                                  normalise_joints, reference_depth)
from rgbddog.net.decode import decode_paper, decode_soft
from rgbddog.camera import KINECT_V2 as cam, orbit_pose, project
from rgbddog.render.scene import render_depth
from rgbddog.body.skeleton import SYMMETRIC_PAIRS


@pytest.fixture(scope="module")
def frame(dogs):
    dog = dogs["german_shepherd"]
    R, t = orbit_pose(dog.neutral_joints[0], 0.0, 60.0, 20.0, 2.5)
    depth, mask = render_depth(dog.neutral_vertices, dog.faces, cam, R, t)
    joints_cam = dog.neutral_joints @ R.T + t
    return depth, mask, joints_cam, project(joints_cam, cam)


def test_crop_follows_algorithm_1(frame):
    depth, mask, joints_cam, uv = frame
    tf = crop_transform(mask)
    ys, xs = np.nonzero(mask)
    corners = tf.forward(np.array([[xs.min() - 0.5, ys.min() - 0.5], [xs.max() + 0.5, ys.max() + 0.5]], float))
    # the box's long side fills 256 of the 293 padded pixels, and the box sits in the middle
    assert (corners[1] - corners[0]).max() == pytest.approx(256 * 256 / 293, abs=1e-6)
    assert np.allclose(corners.mean(0), 127.5, atol=1e-6)
    assert np.allclose(tf.inverse(tf.forward(uv)), uv)
    img = crop_image(depth, mask, tf)
    assert img.shape == (256, 256) and (img > 0).mean() > 0.1 and (img[img > 0] > 1.5).all()
    with pytest.raises(InputError, match="empty"):
        crop_transform(np.zeros_like(mask))


def test_depth_coding_follows_algorithm_2(frame):
    _, mask, joints_cam, uv = frame
    tf = crop_transform(mask)
    j256 = normalise_joints(uv, joints_cam[:, 2], tf)
    assert j256[0, 2] == pytest.approx(joints_cam[0, 2] * 1000 / 8000 * 255)
    assert j256[1, 2] == pytest.approx(((joints_cam[1, 2] - joints_cam[0, 2]) * 1000 / 2000) * 127.5 + 127.5)
    back, uv_back = denormalise_joints(j256, tf, cam.fx, cam.fy, cam.cx, cam.cy)
    assert np.abs(back - joints_cam).max() < 1e-9 and np.abs(uv_back - uv).max() < 1e-9


def test_heatmaps_and_round_trip(frame):
    _, mask, joints_cam, uv = frame
    tf = crop_transform(mask)
    j256 = normalise_joints(uv, joints_cam[:, 2], tf)
    maps = heatmaps(j256)
    assert maps.shape == (129, 64, 64) and np.isclose(maps.max(), 1.0, atol=0.05)
    left, right = SYMMETRIC_PAIRS[0]
    xy_left = maps[3 * left]
    # the left joint's map also shows the right joint, weaker
    r_right = np.clip(np.round((j256[right, :2] + 0.5) / 4 - 0.5).astype(int), 0, 63)
    assert 0.3 < xy_left[r_right[1], r_right[0]] < 0.6 or np.linalg.norm(j256[left, :2] - j256[right, :2]) < 8
    for decode, tol2d in ((decode_paper, 1.0), (decode_soft, 0.7)):
        dec, score = decode(maps[None], 256)
        back, uv_back = denormalise_joints(dec[0], tf, cam.fx, cam.fy, cam.cx, cam.cy)
        err = np.linalg.norm(back - joints_cam, axis=1)
        err2d = np.linalg.norm(uv_back - uv, axis=1)
        assert err2d.mean() < tol2d and err.mean() < 0.04, (decode, err2d.mean(), err.mean())


def test_pair_reassignment_takes_the_second_mode(frame):
    # a network that put both front wrists on the left one: the weaker joint must move to its other mode
    _, mask, joints_cam, uv = frame
    tf = crop_transform(mask)
    j256 = normalise_joints(uv, joints_cam[:, 2], tf)
    maps = heatmaps(j256).reshape(43, 3, 64, 64)
    left, right = SYMMETRIC_PAIRS[1]
    assert np.linalg.norm(j256[left, :2] - j256[right, :2]) > 16
    maps[right] = maps[left] * 0.9                      # same place, lower confidence, mirror mode included
    dec, _ = decode_paper(maps.reshape(1, 129, 64, 64), 256)
    assert np.linalg.norm(dec[0, left, :2] - j256[left, :2]) < 3
    assert np.linalg.norm(dec[0, right, :2] - j256[right, :2]) < 3


def test_relative_coding_round_trip(frame):
    depth, mask, joints_cam, uv = frame
    tf = crop_transform(mask, 128)
    crop_d, crop_m = crop_image(depth, mask, tf), crop_image(mask.astype(float), mask, tf) > 0
    ref = reference_depth(crop_d, crop_m)
    j = normalise_joints(uv, joints_cam[:, 2], tf, offset_range_mm=1000, ref_depth_m=ref)
    back, _ = denormalise_joints(j, tf, cam.fx, cam.fy, cam.cx, cam.cy, offset_range_mm=1000, ref_depth_m=ref)
    assert np.abs(back - joints_cam).max() < 1e-9
    x = depth_input(crop_d[None], crop_m[None], "relative", 1000)
    assert x.shape == (1, 2, 128, 128) and x.dtype == np.float32
    assert np.allclose(x[0, 1], crop_m & (crop_d > 0)) and np.abs(np.median(x[0, 0][crop_m])) < 1e-3
    with pytest.raises(InputError, match="no valid depth"):
        reference_depth(crop_d * 0, crop_m)


def test_unflip_maps_undoes_a_mirrored_crop(frame):
    import torch
    from rgbddog.body.skeleton import MIRROR
    from rgbddog.net.decode import unflip_maps
    _, mask, joints_cam, uv = frame
    j = normalise_joints(uv, joints_cam[:, 2], crop_transform(mask))
    jm = j[MIRROR].copy()
    jm[:, 0] = 255 - jm[:, 0]
    back = unflip_maps(torch.from_numpy(heatmaps(jm)[None]))[0].numpy()
    assert np.abs(back - heatmaps(j)).max() < 1e-5
