import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.camera import KINECT_V2, Intrinsics, load_camera, look_at, orbit_pose, project
from rgbddog.render.raster import rasterize
from rgbddog.render.scene import render_depth


def test_look_at_uses_opencv_axes():
    R, t = look_at([0, 1, -3], [0, 1, 0])
    p = R @ np.array([0.0, 1.0, 0.0]) + t
    assert np.allclose(p, [0, 0, 3])                          # target straight ahead
    assert (R @ [0, 1, 0])[1] < 0                              # world up is image up (camera y down)
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1)


def test_orbit_azimuth_90_is_the_dogs_left():
    R, t = orbit_pose(np.zeros(3), 0.0, 90.0, 0.0, 2.0)
    eye = -R.T @ t
    assert np.allclose(eye, [2, 0, 0], atol=1e-9)              # x is the dog's left
    R, t = orbit_pose(np.zeros(3), 0.0, 0.0, 30.0, 2.0)
    eye = -R.T @ t
    assert eye[2] > 0 and eye[1] > 0


def test_plane_depth_is_exact_and_perspective_correct():
    cam = Intrinsics(64, 48, 50.0, 50.0, 32.0, 24.0)
    # a tilted plane z = 2 + 0.5 x in camera coordinates, as two big triangles
    v = np.array([[-3, -3, 0.5], [3, -3, 3.5], [3, 3, 3.5], [-3, 3, 0.5]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    depth, lab = rasterize(v, f, np.array([1, 1]), cam)
    u, w = np.meshgrid(np.arange(64), np.arange(48))
    # ray (xn, yn, 1) * z hits the plane when z = 2 + 0.5 xn z
    xn = (u - 32.0) / 50.0
    z_true = 2.0 / (1 - 0.5 * xn)
    ok = lab == 1
    assert ok.mean() > 0.9
    assert np.abs(depth[ok] - z_true[ok]).max() < 1e-9


def test_nearest_surface_wins():
    cam = Intrinsics(32, 32, 30.0, 30.0, 16.0, 16.0)
    quad = lambda z: np.array([[-1, -1, z], [1, -1, z], [1, 1, z], [-1, 1, z]], float)
    v = np.concatenate([quad(3.0), quad(2.0)])
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    depth, lab = rasterize(v, f, np.array([1, 1, 2, 2]), cam)
    assert depth[16, 16] == pytest.approx(2.0) and lab[16, 16] == 2


def test_dog_render_mask_and_floor(dogs):
    dog = dogs["beagle"]
    R, t = orbit_pose(dog.neutral_joints[0], 0.0, 90.0, 15.0, 2.0)
    depth, mask = render_depth(dog.neutral_vertices, dog.faces, KINECT_V2, R, t)
    assert mask.sum() > 2000 and (depth[mask] > 1.5).all() and (depth[mask] < 2.5).all()
    assert (depth[~mask] > 0).mean() > 0.3                     # the floor shows in the depth, not in the mask
    root_cam = R @ dog.neutral_joints[0] + t
    u, v = np.round(project(root_cam, KINECT_V2)).astype(int)
    assert mask[v, u] and depth[v, u] < root_cam[2]            # the body's surface is in front of its root joint


def test_camera_files(tmp_path):
    assert load_camera(None) == KINECT_V2 and load_camera("azure_kinect").width == 640
    (tmp_path / "c.json").write_text(json.dumps({"width": 640, "height": 480, "fx": 500, "fy": 500, "cx": 320, "cy": 240}))
    assert load_camera(str(tmp_path / "c.json")).fx == 500
    for bad in ('{"width": 640}', "not json", json.dumps({"width": 640, "height": 480, "fx": -1, "fy": 5, "cx": 1, "cy": 1})):
        (tmp_path / "b.json").write_text(bad)
        with pytest.raises(InputError):
            load_camera(str(tmp_path / "b.json"))


@pytest.fixture(scope="module")
def walk_bvh(tmp_path_factory):
    """A 0.5 s beagle walk (31 frames), generated once for this module's CLI tests."""
    bvh = tmp_path_factory.mktemp("walk") / "m.bvh"
    main(["motion", "generate", "walk", "--dog", "beagle", "--seconds", "0.5", "--out", str(bvh)])
    return bvh


def _exit_code_and_stderr(capsys, argv):
    """main(argv) in-process, for bad input: (its SystemExit code, what it wrote to stderr)."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        main(argv)
    return e.value.code, capsys.readouterr().err


def _the_error_line(stderr):
    """stderr is exactly one 'error: ...' line (the progress bar starts only with the work, after the
    input checks). Anything else (a traceback, a bar's label, a second line) fails."""
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    return lines[-1]


def test_render_cli_writes_the_documented_files(tmp_path, walk_bvh):
    main(["render", "--dog", "beagle", "--motion", str(walk_bvh), "--cam-pose", "60,20,2.5", "--frames", "0:100:10",
          "--out", str(tmp_path / "out")])
    out = tmp_path / "out"
    names = sorted(p.name for p in (out / "depth").iterdir())
    assert names == [f"{i:06d}.png" for i in range(0, 31, 10)]           # STOP past the end: to the end
    d = np.array(Image.open(out / "depth" / names[1]))
    assert d.dtype == np.uint16 and d.shape == (424, 512) and 1000 < d[d > 0].min()
    intr = json.loads((out / "intrinsics.json").read_text())
    assert {"width", "height", "fx", "fy", "cx", "cy"} <= set(intr)
    rows = list(csv.reader(open(out / "gt.csv")))
    assert rows[0][:7] == ["frame", "in_view", "root_x", "root_y", "root_z", "root_u", "root_v"]
    assert len(rows[0]) == 2 + 43 * 5 and len(rows) == 5
    r1 = [float(x) for x in rows[2]]
    x, y, z, u, v = r1[2:7]
    assert abs(u - (intr["fx"] * x / z + intr["cx"])) < 1e-3 and abs(v - (intr["fy"] * y / z + intr["cy"])) < 1e-3
    m = np.array(Image.open(out / "mask" / names[1]))
    assert m[int(round(v)), int(round(u))] == 255


def test_render_cli_bad_input(tmp_path, walk_bvh, capsys):
    (tmp_path / "cam.json").write_text("{}")
    code, err = _exit_code_and_stderr(capsys, ["render", "--dog", "beagle", "--motion", str(walk_bvh), "--camera",
                                               str(tmp_path / "cam.json"), "--out", str(tmp_path / "o")])
    assert code == 2 and "camera file" in _the_error_line(err) and not (tmp_path / "o").exists()
    code, err = _exit_code_and_stderr(capsys, ["render", "--dog", "beagle", "--motion", str(walk_bvh), "--cam-pose",
                                               "90,95,3", "--out", str(tmp_path / "o2")])
    assert code == 2 and "elevation" in _the_error_line(err) and not (tmp_path / "o2").exists()


def test_render_cli_bad_input_in_a_real_process(tmp_path):
    """The one subprocess test: only a real `python -m rgbddog` shows what a user sees -- the entry point
    (__main__), the process's exit status and everything on stderr (nothing escapes main(): no traceback,
    no stray warnings). Failing on the camera file, before any motion is read, keeps it to ~3 s."""
    (tmp_path / "cam.json").write_text("{}")
    r = subprocess.run([sys.executable, "-m", "rgbddog", "render", "--dog", "beagle", "--motion",
                        str(tmp_path / "unread.bvh"), "--camera", str(tmp_path / "cam.json"), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stdout == "", r.stderr
    assert _the_error_line(r.stderr).startswith("error: camera file ") and not (tmp_path / "o").exists()


def test_a_camera_looking_away_is_refused_before_writing(tmp_path, dogs):
    from rgbddog.io.bvh import neutral_motion
    from rgbddog.render.sequence import render_sequence
    dog = dogs["beagle"]
    R, t = look_at(dog.neutral_joints[0] + [0, 0, 2.0], dog.neutral_joints[0] + [0, 0, 5.0])   # dog behind the camera
    with pytest.raises(InputError, match="outside"):
        render_sequence(dog, neutral_motion(dog), KINECT_V2, R, t, range(1), tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_kinect_axial_noise_follows_the_stated_curve():
    from dataclasses import replace
    from rgbddog.render.noise import KinectV2Noise, apply_kinect_v2
    cam = KINECT_V2
    model = replace(KinectV2Noise(), holes_per_image=0.0)
    for z in (1.0, 2.0, 3.0):
        v = np.array([[-20, -20, z], [20, -20, z], [20, 20, z], [-20, 20, z]], float)
        clean, _ = rasterize(v, np.array([[0, 1, 2], [0, 2, 3]]), np.array([1, 1]), cam)
        noisy = apply_kinect_v2(clean, cam.fx, cam.fy, cam.cx, cam.cy, np.random.default_rng(0), model)
        centre = (slice(50, -50), slice(50, -50))
        diff = (noisy - clean)[centre]
        sigma = np.sqrt(diff.std() ** 2 - 1e-6 / 12)        # remove the 1 mm quantisation's share
        assert abs(sigma - model.sigma(z)) < 0.1 * model.sigma(z), (z, sigma, model.sigma(z))


def test_kinect_noise_edges_range_and_dropouts(dogs):
    from rgbddog.render.noise import apply_kinect_v2
    dog = dogs["beagle"]
    R, t = orbit_pose(dog.neutral_joints[0], 0.0, 90.0, 15.0, 2.0)
    clean, mask = render_depth(dog.neutral_vertices, dog.faces, KINECT_V2, R, t)
    noisy = apply_kinect_v2(clean, KINECT_V2.fx, KINECT_V2.fy, KINECT_V2.cx, KINECT_V2.cy, np.random.default_rng(1))
    assert (noisy[clean > 5.0] == 0).all()                       # beyond the working range: no reading
    assert np.allclose(noisy * 1000, np.round(noisy * 1000))     # whole millimetres
    # mixed pixels: some readings between the dog and the floor behind it, where neither surface is
    between = (noisy > 0) & (clean > 0) & ~mask & (np.abs(noisy - clean) > 0.05) & (clean < 4.0)
    assert between.sum() > 5
    assert (noisy[mask] > 0).mean() > 0.8                        # the dog is mostly still there


def test_structured_light_plane_and_projector_shadow():
    from rgbddog.render.structured_light import BASELINE, SUBPIXEL, structured_light_depth
    cam = Intrinsics(160, 120, 115.0, 115.0, 80.0, 60.0)
    wall = np.array([[-5, -5, 2.5], [5, -5, 2.5], [5, 5, 2.5], [-5, 5, 2.5]], float)
    box = np.array([[-0.15, -0.15, 1.5], [0.15, -0.15, 1.5], [0.15, 0.15, 1.5], [-0.15, 0.15, 1.5]], float)
    quads = np.array([[0, 1, 2], [0, 2, 3]])
    # a bare wall: right depth, quantised in 1/8-pixel disparity steps
    d = structured_light_depth(wall, quads, np.array([1, 1]), cam)
    ok = d > 0
    assert ok.mean() > 0.7 and np.median(np.abs(d[ok] - 2.5)) < 0.01
    disp = cam.fx * BASELINE / d[ok]
    steps = (disp - cam.fx * BASELINE / 2.5) * SUBPIXEL
    assert np.abs(steps - np.round(steps)).max() < 0.05
    # a plate in front of the wall: the projector (to the camera's right) shadows the wall on the plate's
    # left, about fx * baseline * (1/1.5 - 1/2.5) = 2.3 pixels wide
    verts = np.concatenate([wall, box])
    faces = np.concatenate([quads, quads + 4])
    d = structured_light_depth(verts, faces, np.array([1, 1, 2, 2]), cam)
    row = d[60]
    plate = np.nonzero(np.abs(row - 1.5) < 0.05)[0]
    left, right = plate.min(), plate.max()
    assert (row[left - 2:left] == 0).all()                 # shadow beside the plate
    assert (row[left - 9:left - 5] > 2.3).all() and (row[right + 6:right + 10] > 2.3).all()   # lit wall beyond
