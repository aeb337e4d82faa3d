import numpy as np
import pytest

from rgbddog.eval.metrics import format_table, head_scale, metrics_2d, metrics_3d, procrustes_align
from rgbddog.body.rotations import rotvec_to_matrix
from rgbddog.body.skeleton import JOINT_INDEX


def _skeletons(n=4, seed=0):
    """n synthetic 43-joint skeletons (metres, 2 m in front of the camera), each of its own size, so each
    frame has its own head length: the metrics are pure maths, no dog mesh needed."""
    rng = np.random.default_rng(seed)
    size = rng.uniform(0.5, 1.5, (n, 1, 1))
    return size * rng.normal(0.0, 0.2, (n, 43, 3)) + [0.0, 0.0, 2.0]


def test_procrustes_recovers_a_similarity_transform():
    gt = _skeletons()
    R = rotvec_to_matrix(np.array([[0.3, -1.1, 0.4], [2.5, 0.1, -0.7], [0.0, 0.0, 3.0], [-1.2, 0.8, 0.2]]))
    scale = np.array([1.7, 0.6, 1.0, 2.3])[:, None, None]             # a different transform per frame
    pred = scale * np.einsum("fij,fkj->fki", R, gt) + [[[0.5, -0.2, 3.0]], [[-1.0, 0.4, 0.2]], [[0, 0, 0]], [[2, 2, 2]]]
    assert np.abs(procrustes_align(pred, gt) - gt).max() < 1e-9
    m = metrics_3d(pred, gt)
    assert m["PA-MPJPE"]["All"] < 1e-8 and m["PA-PCK3D"]["All"] == 1.0
    assert m["MPJPE"]["All"] > 1.0                      # rotation and scale are errors without alignment


def test_head_units_and_pck_threshold():
    gt = _skeletons()
    s = head_scale(gt)
    head = np.linalg.norm(gt[:, JOINT_INDEX["head"]] - gt[:, JOINT_INDEX["nose"]], axis=-1)
    assert np.ptp(head) > 0.05                                  # the frames' head bones differ: per-frame units
    assert np.allclose(s * head, 2.0)
    # every joint but the root moved by 0.9 head units: PCK counts them, 1.1 units does not
    for shift, pck in ((0.9, 1.0), (1.1, 1 / 43)):
        pred = gt.copy()
        pred[:, 1:, 0] += shift / s[:, None]
        m = metrics_3d(pred, gt)
        assert m["PCK3D"]["All"] == pytest.approx(pck) and m["MPJPE"]["All"] == pytest.approx(shift * 42 / 43)


def test_pck2d_and_table():
    gt = np.zeros((2, 43, 2))
    pred = gt + [[3.0, 4.0]]                             # 5 px off
    m = metrics_2d(pred, gt, np.array([100 ** 2, 120 ** 2]))       # thresholds 5 and 6 px
    assert m["PCK2D"]["All"] == 1.0 and m["px"]["All"] == pytest.approx(5.0)
    assert metrics_2d(pred, gt, np.array([90 ** 2, 90 ** 2]))["PCK2D"]["All"] == 0.0
    text = format_table([("dog1", "network", m)])
    assert "All" in text.splitlines()[0] and "PCK2D" in text and "1.000" in text


def _walking(n=40, amplitude=0.1, phase=(0.0, np.pi, np.pi, 0.0)):
    """A trunk moving along +x with each paw swinging sinusoidally forward and back from the top of its leg
    (a stand-in walk: joints other than the legs stay at the root)."""
    from rgbddog.eval.metrics import SWING_LEGS
    t = np.linspace(0.0, 2.0, n)
    j = np.zeros((n, 43, 3)) + [0.0, 0.0, 2.0]
    j[:, :, 0] += 0.5 * t[:, None]                                        # the dog travels (camera frame)
    for (top, paw), ph, side in zip(SWING_LEGS, phase, (0.1, -0.1, 0.1, -0.1)):
        x0 = 0.3 if "Arm" in top else -0.3
        j[:, JOINT_INDEX[top]] += [x0, -0.2, side]
        j[:, JOINT_INDEX[paw]] = j[:, JOINT_INDEX[top]] + np.stack(
            [amplitude * np.sin(2 * np.pi * t + ph), np.full(n, 0.3), np.zeros(n)], -1)
    return j


def test_paw_swing_correlation():
    from rgbddog.eval.metrics import SWING_LEGS, paw_swing_correlation
    gt = _walking()
    assert np.allclose(paw_swing_correlation(gt, gt), 1.0)
    # moved, each paw's swing half as long and 2 cm further forward: still in time
    pred = gt + [0.3, -0.1, 0.5]
    for top, paw in SWING_LEGS:
        t, p = JOINT_INDEX[top], JOINT_INDEX[paw]
        pred[:, p] = pred[:, t] + 0.5 * (gt[:, p] - gt[:, t]) + [0.02, 0.0, 0.0]
    assert np.allclose(paw_swing_correlation(pred, gt), 1.0)
    # left and right legs exchanged: each predicted paw swings in anti-phase with the true one
    swapped = _walking(phase=(np.pi, 0.0, 0.0, np.pi))
    assert np.allclose(paw_swing_correlation(swapped, gt), -1.0)
    # a still true leg (4 mm of swing) -> NaN; a predicted leg that does not move while the true one swings -> 0
    assert np.isnan(paw_swing_correlation(gt, _walking(amplitude=0.004))).all()
    assert np.allclose(paw_swing_correlation(np.repeat(gt[:1], len(gt), 0), gt), 0.0)


def test_turned_round():
    from rgbddog.eval.metrics import turned_round
    gt = _walking()
    assert not turned_round(gt, gt).any()
    # the same dog turned 180 degrees about the vertical (camera y) in every second frame; 60 degrees in the others
    R180, R60 = rotvec_to_matrix(np.array([0.0, np.pi, 0.0])), rotvec_to_matrix(np.array([0.0, np.pi / 3, 0.0]))
    pred = gt.copy()
    pred[::2] = gt[::2] @ R180.T
    pred[1::2] = gt[1::2] @ R60.T
    assert turned_round(pred, gt).tolist() == [k % 2 == 0 for k in range(len(gt))]
    assert np.abs(procrustes_align(pred, gt) - gt).max() < 1e-9   # Procrustes turns it back: PA-MPJPE cannot tell
