import numpy as np

from rgbddog.camera import KINECT_V2 as cam, orbit_pose
from rgbddog.render.scene import render_depth
from rgbddog.segment import dog_mask
from rgbddog.segment.floor import mask_from_depth


def test_mask_from_depth_finds_the_dog_on_the_floor(dogs):
    dog = dogs["beagle"]
    R, t = orbit_pose(dog.neutral_joints[0], 0.0, 70.0, 25.0, 2.2)
    depth, mask = render_depth(dog.neutral_vertices, dog.faces, cam, R, t)     # with the floor
    found = mask_from_depth(depth, cam.fx, cam.fy, cam.cx, cam.cy)
    iou = (found & mask).sum() / (found | mask).sum()
    assert iou > 0.85, iou


def test_a_given_mask_wins():
    depth = np.full((cam.height, cam.width), 2.0)
    given = np.zeros(depth.shape, bool)
    given[10:20, 30:40] = True
    assert (dog_mask(depth, cam, given) == given).all()
