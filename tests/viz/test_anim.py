"""`motion view` / `motion_gif` on a predicted-style BVH (frame 0 a walking pose, turned and moved in the
floor frame) and on a neutral-first one (the dataset's convention): binding and framing."""
import numpy as np
import pytest

from rgbddog.body.dog import make_dog
from rgbddog.body.motion import Motion
from rgbddog.body.params import preset
from rgbddog.body.rotations import axis_angle_to_quat, matrix_to_quat, quat_multiply, quat_to_matrix
from rgbddog.io.bvh import read_bvh, write_bvh
from rgbddog.motion.bind import dog_for_motion, frame0_is_neutral, with_neutral_first
from rgbddog.motion.generate import ActionSpec, generate


@pytest.fixture(scope="module")
def walk():
    dog = make_dog(preset("beagle"))
    m, _ = generate(dog, ActionSpec("walk", seconds=1))
    return dog, m


def predicted_style(m: Motion) -> Motion:
    """No neutral frame; frame 0 is the walk's first pose. Turned 100 degrees about y and moved, as a
    prediction in the floor frame (y up, floor y = 0, the dog near but not at the origin)."""
    aa = np.array([0.0, np.radians(100.0), 0.0])
    R = quat_to_matrix(axis_angle_to_quat(aa))
    q = m.quats.copy()
    q[:, 0] = quat_multiply(np.broadcast_to(axis_angle_to_quat(aa), q[:, 0].shape), q[:, 0])
    root = m.root_pos @ R.T + [0.4, 0.0, -0.3]
    return Motion(m.offsets, q, root, m.translations, m.frame_time)


def gif_frames(path):
    from PIL import Image, ImageSequence
    return [np.asarray(f.convert("RGB")).astype(int) for f in ImageSequence.Iterator(Image.open(path))]


def dog_pixels(rgb):
    """The tan mesh and the dark-red skeleton; the white background, grey ground line and black title are not."""
    return rgb[..., 0] - rgb[..., 2] > 40


def test_predicted_bvh_is_drawn_upright_and_whole(walk, tmp_path):
    beagle, m = walk
    path = tmp_path / "skeleton.bvh"
    write_bvh(path, predicted_style(m))
    motion = read_bvh(path)
    assert not frame0_is_neutral(motion)
    dog, shown = dog_for_motion(motion, preset("beagle"), rest="auto")
    np.testing.assert_allclose(shown.joints(), motion.joints(), atol=1e-5)     # the file's joints, untouched
    # bound to the file's OFFSETs in the beagle's stance: the beagle's own skeleton and about its flesh
    np.testing.assert_allclose(dog.neutral_joints - dog.neutral_joints[0],
                               beagle.neutral_joints - beagle.neutral_joints[0], atol=1e-4)
    np.testing.assert_allclose(np.ptp(dog.neutral_vertices, 0), np.ptp(beagle.neutral_vertices, 0), atol=0.03)
    verts = dog.pose(shown.quats[::10], shown.root_pos[::10], shown.translations[::10])
    withers = beagle.params.withers_height
    length = np.ptp(beagle.neutral_vertices[:, [0, 2]], axis=0).max()
    for v in verts:                 # upright: as tall as a dog, longer than tall, not torn (as long as a dog)
        assert np.linalg.norm(np.ptp(v[:, [0, 2]], axis=0)) < 1.35 * length
        height = np.ptp(v[:, 1])
        assert 0.9 * withers < height < 1.5 * withers, height
        assert height < np.ptp(v[:, [0, 2]], axis=0).max()
        assert abs(v[:, 1].min()) < 0.05                                          # on the floor

    from rgbddog.cli import main
    out = tmp_path / "pred.gif"
    main(["motion", "view", str(path), "--dog", "beagle", "--out", str(out), "--max-frames", "4"])
    frames = gif_frames(out)
    assert len(frames) == 4
    for k, rgb in enumerate(frames):
        dogpx = dog_pixels(rgb)
        assert dogpx.sum() > 3000, k                                              # the dog is drawn
        border = np.ones_like(dogpx)
        border[3:-3, 3:-3] = False
        assert not (dogpx & border).any(), k                                      # and not cut off
        ys, xs = np.nonzero(dogpx)
        assert ys.max() > 0.6 * rgb.shape[0] and ys.min() > 0.1 * rgb.shape[0], k  # standing in the lower part


def test_neutral_first_bvh_keeps_its_frame0_and_view(walk, tmp_path):
    """The dataset's convention is drawn as before: the flesh on frame 0, the view 1.3 times the dog."""
    from rgbddog.viz.anim import _fitting_span
    from rgbddog.viz.meshplot import project
    beagle, m = walk
    path = tmp_path / "walk.bvh"
    write_bvh(path, with_neutral_first(beagle, m))
    motion = read_bvh(path)
    assert frame0_is_neutral(motion)
    dog, shown = dog_for_motion(motion, preset("beagle"), rest="auto")
    # the old binding: a dog on frame 0's joints, each rotation a change from frame 0
    old = make_dog(preset("beagle"), joints=motion.joints()[0])
    np.testing.assert_allclose(dog.offsets, old.offsets)
    delta = np.swapaxes(quat_to_matrix(motion.quats[0])[None], -1, -2) @ quat_to_matrix(motion.quats)
    q = matrix_to_quat(quat_to_matrix(old.neutral_quats)[None] @ delta)
    np.testing.assert_allclose(shown.quats[:, 1:], q[:, 1:])
    # nothing reaches the edge of the old view, so the view is unchanged
    verts = dog.pose(shown.quats[::15], shown.root_pos[::15], shown.translations[::15])
    joints = shown.joints()[::15]
    centres = [project(v.mean(0, keepdims=True) * [1, 0, 1], -60.0, 15.0)[0] for v in verts]
    span = 1.3 * float(np.ptp(dog.neutral_vertices, axis=0).max())
    assert _fitting_span(verts, joints, centres, -60.0, 15.0, margin=0.0) <= span


def test_foreign_offsets_keep_frame0(walk):
    """OFFSETs not in rgbddog's common pose (another tool's rest pose): frame 0 stays the rest skeleton."""
    _, m = walk
    bent = m.offsets.copy()
    bent[1:] = bent[1:] @ quat_to_matrix(axis_angle_to_quat(np.array([0.3, 0.0, 0.0]))).T
    assert frame0_is_neutral(Motion(bent, m.quats, m.root_pos, m.translations, m.frame_time))
