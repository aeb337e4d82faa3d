"""Decoding and test-time augmentation (net.decode, net.infer) on hand-made maps and a stand-in network."""
from types import SimpleNamespace

import numpy as np
import torch
import torch.nn.functional as F

from rgbddog.body.skeleton import SYMMETRIC_PAIRS
from rgbddog.data.targets import heatmaps
from rgbddog.net.decode import decode_paper, decode_soft
from rgbddog.net.infer import predict_joints, zoom_crops


def test_soft_decoder_keeps_left_and_right_on_the_same_pixels():
    # seen from the side, a left and a right leg joint project onto the same pixel at different depths
    rng = np.random.default_rng(0)
    joints = rng.uniform(20, 108, (1, 43, 3)).astype(np.float32)
    a, b = SYMMETRIC_PAIRS[0]
    joints[0, b, :2] = joints[0, a, :2]
    joints[0, b, 2] = joints[0, a, 2] + 30.0
    maps = heatmaps(joints, 128, 32)
    soft, _ = decode_soft(maps, 128)
    assert np.abs(soft[0, [a, b]] - joints[0, [a, b]]).max() < 1.5
    paper, _ = decode_paper(maps, 128)               # the paper's rule sends one of them to its second mode
    assert np.linalg.norm(paper[0, [a, b]] - joints[0, [a, b]], axis=-1).max() > 10.0


class BlobNet(torch.nn.Module):
    """Stand-in network: every joint's maps peak where channel 1 of the input is lit (xy and xz: column x,
    yz: column y), so decoded joints follow the lit blob through any zoom."""
    cfg = SimpleNamespace(input_size=128)

    def forward(self, x):
        m = F.avg_pool2d(x[:, 1:2].float(), 4)                     # (B, 1, 32, 32), row y, column x
        one = torch.cat([m, m.transpose(-1, -2), m], 1)            # xy, yz (column y), xz
        return [one.repeat(1, 43, 1, 1)]


def test_scale_augmentation_maps_joints_back_to_the_crop():
    x = np.zeros((2, 2, 128, 128), np.float32)
    x[0, :, 36:44, 76:84] = 1.0                     # blob centred at column 79.5, row 39.5
    x[1, :, 84:92, 20:28] = 1.0                     # column 23.5, row 87.5
    truth = np.array([[79.5, 39.5], [23.5, 87.5]])
    for scales in ((1.0,), (0.9,), (1.1,), (0.9, 1.0, 1.1)):
        j, score = predict_joints(BlobNet(), x, flip=False, scales=scales, bf16=False)
        assert j.shape == (2, 43, 3) and score.shape == (2, 43)
        assert np.abs(j[:, :, :2] - truth[:, None]).max() < 1.0, (scales, j[:, 0, :2])


def test_zoom_moves_a_pixel_as_documented():
    x = torch.zeros(1, 1, 128, 128)
    x[0, 0, 50, 40] = 1.0
    c = 127 / 2
    for scale, shift in ((1.1, (0.0, 0.0)), (0.9, (5.0, -3.0))):
        z = zoom_crops(x, torch.tensor([scale]), torch.tensor([shift]))
        r, col = torch.nonzero(z[0, 0] > 0).float().mean(0)
        want = (np.array([40.0, 50.0]) - c) * scale + c + shift
        assert np.abs(np.array([float(col), float(r)]) - want).max() < 1.0


# ---------------------------------------------------------------- the crop's box grown to a first pass's joints

def test_grown_box_takes_in_joints_well_beyond_it_never_shrinks_and_stays_in_the_image():
    from rgbddog.net.infer import GROW_BEYOND_PX, grown_boxes
    mask = np.zeros((100, 120), bool)
    mask[40:60, 30:80] = True                                   # box x 30..79, y 40..59
    uv = np.full((2, 43, 2), 50.0)
    uv[0, 0] = (20.5, 45.0)                                     # a tail tip well left of the mask
    uv[0, 1] = (79 + 0.5 * GROW_BEYOND_PX, 58.0)                # a muzzle just past its right side
    uv[1, 0] = (-15.0, 130.0)                                   # a joint outside the image
    boxes = grown_boxes([mask, mask], uv, 120, 100)
    assert np.allclose(boxes[0], (20.5, 79, 40, 59))
    assert np.allclose(boxes[1], (0, 79, 40, 99))


def test_predict_frames_grows_only_the_frames_asked_and_crops_them_from_the_grown_box():
    from rgbddog.camera import Intrinsics
    from rgbddog.net.config import HourglassConfig
    from rgbddog.net.infer import camera_joints, grown_boxes, predict_frames, prepare_frame
    from rgbddog.net.model import StackedHourglass
    torch.manual_seed(0)
    model = StackedHourglass(HourglassConfig.named("cpu_small")).eval()
    cam = Intrinsics(width=512, height=424, fx=365.0, fy=365.0, cx=256.0, cy=212.0)
    depth = np.full((424, 512), 3.0)
    depth[200:240, 230:290] = 2.0
    mask = np.zeros(depth.shape, bool)
    mask[200:240, 240:290] = True                               # misses the dog's left 10 columns
    frames, get = np.array([7, 8]), (lambda i: depth)
    plain = predict_frames(model, cam, frames, get, [mask, mask], flip=False, scales=(1.0,))
    mixed = predict_frames(model, cam, frames, get, [mask, mask], flip=False, scales=(1.0,), grow_box=[True, False])
    assert np.allclose(mixed.joints_cam[1], plain.joints_cam[1])          # not asked: unchanged
    # asked: the crop of the box grown to the plain pass's joints (before the side check, which only reorders)
    first = predict_frames(model, cam, frames[:1], get, [mask], flip=False, scales=(1.0,), side_check=False)
    box = grown_boxes([mask], first.uv, cam.width, cam.height)[0]
    assert box[0] < 240 or box[1] > 289 or box[2] < 200 or box[3] > 239      # it did grow
    x, tf, ref = prepare_frame(depth, mask, model, box)
    j, s = predict_joints(model, x[None])
    jc, _, _ = camera_joints(j, s, np.array([[tf.a, tf.bx, tf.by]]), np.array([ref]),
                             np.array([[cam.fx, cam.fy, cam.cx, cam.cy]]), model.cfg)
    assert np.allclose(mixed.joints_cam[0], jc[0], atol=1e-5)
