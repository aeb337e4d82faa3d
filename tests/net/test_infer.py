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
