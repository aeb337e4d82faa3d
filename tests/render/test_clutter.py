"""Cluttered scenes (render.clutter) and the extra-meshes hook of render_depth."""
import numpy as np

from rgbddog.camera import KINECT_V2 as cam, orbit_pose
from rgbddog.render.clutter import SCENE_NAMES, panel_mesh, render_clutter
from rgbddog.render.scene import render_depth


def test_extra_meshes_hide_the_dog_and_default_is_unchanged(dogs):
    dog = dogs["beagle"]
    R, t = orbit_pose(dog.neutral_joints[0], 0.0, 90.0, 15.0, 2.0)
    d0, m0 = render_depth(dog.neutral_vertices, dog.faces, cam, R, t)
    d1, m1 = render_depth(dog.neutral_vertices, dog.faces, cam, R, t, extra=())
    assert (d0 == d1).all() and (m0 == m1).all()
    eye = -R.T @ t
    mid = 0.5 * (eye + dog.neutral_joints[0])              # a 20 cm board half way to the camera
    side = np.cross(dog.neutral_joints[0] - eye, [0.0, 1.0, 0.0])
    side *= 0.2 / np.linalg.norm(side)
    board = panel_mesh(mid - side / 2 - [0.0, 1.0, 0.0], side, [0.0, 2.0, 0.0], (2, 4))
    d2, m2 = render_depth(dog.neutral_vertices, dog.faces, cam, R, t, extra=[board])
    hidden = m0 & ~m2
    assert hidden.sum() > 100 and not (m2 & ~m0).any()      # the mask is the dog pixels left visible
    assert (d2[hidden] < d0[hidden] - 0.3).all()            # the board is nearer there


def test_scenes_render_and_the_person_passes(tmp_path):
    assert set(SCENE_NAMES) >= {"open", "corner", "fence", "chair", "person", "in_out"}
    r = render_clutter("person", frames=5, static_dog=True, noise=False)
    assert r["depth"].shape == (5, cam.height, cam.width) and r["masks"].shape == r["depth"].shape
    assert all(m.sum() > 1000 for m in r["masks"])
    assert (r["depth"][r["masks"]] > 0).all()
    tall = [(d > 0) & ~m for d, m in zip(r["depth"], r["masks"])]
    assert sum(t.sum() for t in tall) > 0
    r = render_clutter("in_out", frames=5, static_dog=True)
    shown = r["masks"].any((1, 2))
    assert shown.any() and not shown.all()                  # the dog walks into and out of view
