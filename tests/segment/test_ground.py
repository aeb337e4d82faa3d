"""The recording's floor plane (segment.ground.floor_plane) and the floor frame it gives."""
import numpy as np

from rgbddog.camera import KINECT_V2 as cam, orbit_pose
from rgbddog.render.scene import render_depth
from rgbddog.segment.ground import floor_frame, floor_plane


def _plane_depth(n, d, noise, rng):
    """(H, W) depth (m) of the plane n.p + d = 0 seen by the Kinect v2, with Gaussian noise; 0 above the horizon."""
    v, u = np.mgrid[0:cam.height, 0:cam.width]
    rays = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones(u.shape)], -1)
    with np.errstate(divide="ignore"):
        z = -d / (rays @ n)
    z = np.where((z > 0) & (z < 6), z + rng.normal(0, noise, z.shape), 0.0)
    return z


def test_floor_plane_of_a_noisy_tilted_plane():
    rng = np.random.default_rng(1)
    n = np.array([0.05, -0.8, -0.45])
    n /= np.linalg.norm(n)
    frames, masks = [], []
    for k in range(12):
        depth = _plane_depth(n, 1.3, 0.005, rng)
        mask = np.zeros(depth.shape, bool)
        mask[220:330, 200:300] = True
        depth[mask] = 1.5                                 # a "dog" nearer than the floor, masked out
        frames.append(depth)
        masks.append(mask)
    got_n, got_d = floor_plane(np.array(frames), np.array(masks), cam)
    angle = np.degrees(np.arccos(min(1.0, got_n @ n)))
    assert angle < 0.3 and abs(got_d - 1.3) < 0.005, (angle, got_d)
    assert floor_plane(np.zeros((3, cam.height, cam.width)), None, cam) is None       # no readings


def test_no_floor_in_a_frame_without_one(dogs):
    dog = dogs["beagle"]
    R, t = orbit_pose(dog.neutral_joints[0], 0.0, 70.0, 25.0, 2.2)
    depth, mask = render_depth(dog.neutral_vertices, dog.faces, cam, R, t, floor=False)
    assert floor_plane(depth[None], mask[None], cam) is None
    with_floor, mask = render_depth(dog.neutral_vertices, dog.faces, cam, R, t)
    n, d = floor_plane(with_floor[None], mask[None], cam)
    assert np.degrees(np.arccos(min(1.0, n @ (R @ [0, 1, 0])))) < 0.5


def test_floor_frame_axes_and_origin():
    n = np.array([0.0, -np.cos(0.4), -np.sin(0.4)])      # camera pitched down by 0.4 rad
    d, root = 1.2, np.array([0.1, 0.6, 2.0])
    T = floor_frame(n, d, root)
    R = T[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[1], n)                           # y up = the normal
    p_root = R @ root + T[:3, 3]
    assert np.allclose(p_root[[0, 2]], 0) and np.isclose(p_root[1], root @ n + d)   # above the origin
    foot = root - (root @ n + d) * n
    assert abs((R @ foot + T[:3, 3])[1]) < 1e-12          # the floor at y = 0
    view = R @ [0, 0, 1.0]
    assert view[2] < 0 and abs(view[0]) < 1e-12           # the camera looks along -z
    assert (R @ [1.0, 0, 0])[0] > 0.99                    # x: the camera's right
