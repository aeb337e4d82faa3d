"""The Python API is what the CLI runs: rgbddog.predict on a recording gives the joints `rgbddog predict`
writes, Prediction.save writes the same files, and arrays in give what the recording gives."""
import subprocess
import sys

import numpy as np
import pytest

import rgbddog
from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.io.joints_csv import read_joints3d
from rgbddog.io.recording import read_recording


def test_api_equals_cli(recording, tmp_path, capsys):
    main(["predict", str(recording), "--out", str(tmp_path / "cli"), "--no-overlays", "--no-meshes"])
    pred = rgbddog.predict(recording)                     # the CLI's defaults are the API's
    f, j, s = read_joints3d(tmp_path / "cli" / "joints3d.csv")
    assert (f == pred.frames).all() and np.abs(j - pred.joints3d).max() <= 1e-6      # the CSV has 6 decimals
    fn, jn, _ = read_joints3d(tmp_path / "cli" / "joints3d_network.csv")
    assert np.abs(jn - pred.network_joints3d).max() <= 1e-6
    assert pred.joints3d.shape == (8, 43, 3) and pred.scores.shape == (8, 43) and pred.joints2d.shape == (8, 43, 2)
    assert not pred.flagged.any() and pred.fit.quats.shape == (8, 43, 4) and pred.dog is not None
    assert pred.config.fps == 2.0                         # the recording's (intrinsics.json), not 30
    names = pred.save(tmp_path / "api", meshes=False, overlays=False)
    assert "skeleton.bvh" in names and "shape.json" in names
    for name in ("joints3d.csv", "joints2d.csv", "joints3d_network.csv", "skeleton.bvh", "shape.json", "animation.glb"):
        assert (tmp_path / "api" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name


def test_arrays_in_same_as_recording(recording):
    rec = read_recording(recording)
    from_path = rgbddog.predict(recording, refine="none", flip=False, scales=(1.0,))
    from_mm = rgbddog.predict(rec.depth_mm, rec.cam, rec.masks, refine="none", flip=False, scales=(1.0,))
    from_m = rgbddog.predict(rec.depth_mm / 1000.0, {"width": 512, "height": 424, "fx": rec.cam.fx, "fy": rec.cam.fy,
                             "cx": rec.cam.cx, "cy": rec.cam.cy}, rec.masks, refine="none", flip=False, scales=(1.0,))
    assert np.abs(from_path.joints3d - from_mm.joints3d).max() < 1e-9
    assert np.abs(from_path.joints3d - from_m.joints3d).max() < 1e-9
    assert (from_mm.frames == np.arange(8)).all() and from_mm.fit is None
    with pytest.raises(InputError, match="intrinsics"):
        rgbddog.predict(rec.depth_mm)
    with pytest.raises(InputError, match="decoder"):
        rgbddog.predict(recording, decoder="argmax")
    with pytest.raises(InputError, match="masks"):
        rgbddog.predict(rec.depth_mm, rec.cam, rec.masks[:2])


def test_explicit_fps_overrides_the_recordings(recording, tmp_path):
    from PIL import Image
    from rgbddog.io.bvh import read_bvh
    pred = rgbddog.predict(recording, refine="prior", flip=False, scales=(1.0,), fps=12.5)
    assert pred.config.fps == 12.5
    pred.save(tmp_path, meshes=False, overlays=False, video="v.gif")
    assert abs(read_bvh(tmp_path / "skeleton.bvh").frame_time - 0.08) < 1e-9
    with Image.open(tmp_path / "v.gif") as gif:
        assert gif.info["duration"] == 80
    _check_frames(pred, tmp_path)
    rec = read_recording(recording)
    arrays = rgbddog.predict(rec.depth_mm, "kinect_v2", refine="none", flip=False, scales=(1.0,))
    assert arrays.config.fps == 30.0                      # no recording rate: the default
    assert arrays.world == "floor" and arrays.cam_to_world.shape == (4, 4)
    no_floor = rgbddog.predict(rec.depth_mm * rec.masks, "kinect_v2", rec.masks, refine="none", flip=False,
                               scales=(1.0,))            # only the dog's pixels: no floor to fit
    assert no_floor.world.startswith("camera (no floor") and no_floor.cam_to_world is None
    with pytest.raises(InputError, match="--fps"):
        rgbddog.predict(recording, fps=0)


def _check_frames(pred, tmp_path):
    """frame="floor" (the default): the BVH and glTF in the floor frame, frame.json says so; the camera frame
    (--frame camera, or no floor found): the camera frame turned 180 degrees about x, as before."""
    import json
    from dataclasses import replace
    from rgbddog.io.bvh import read_bvh
    assert pred.config.frame == "floor" and pred.world == "floor"
    frame = json.loads((tmp_path / "frame.json").read_text())
    T = np.array(frame["cam_to_world"])
    assert frame["frame"] == "floor" and np.allclose(T, pred.cam_to_world)
    ok = ~pred.flagged
    world = read_bvh(tmp_path / "skeleton.bvh").joints()[ok]
    assert np.abs(world - (pred.fit.joints_cam[ok] @ T[:3, :3].T + T[:3, 3])).max() < 1e-4
    data = (tmp_path / "animation.glb").read_bytes()
    doc = json.loads(data[20:20 + int.from_bytes(data[12:16], "little")])
    assert doc["nodes"][0]["name"] == "camera_to_world" and np.allclose(doc["nodes"][0]["translation"], T[:3, 3])
    cam = replace(pred, world="camera", cam_to_world=None, floor=None)
    cam.save(tmp_path / "cam", meshes=False, overlays=False)
    world = read_bvh(tmp_path / "cam" / "skeleton.bvh").joints()[ok]
    assert np.abs(world - pred.fit.joints_cam[ok] * [1, -1, -1]).max() < 1e-4
    assert json.loads((tmp_path / "cam" / "frame.json").read_text())["frame"] == "camera"
    with pytest.raises(InputError, match="frame"):
        rgbddog.predict("no-such-recording", frame="world")


def test_import_does_not_load_torch():
    code = "import rgbddog, rgbddog.cli, sys; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_box_grows_for_masks_found_from_the_depth_only(recording, monkeypatch):
    """PredictConfig.grow_box runs the first pass (`net.infer.grown_boxes`) where the segmenter found
    the masks, and changes nothing where they are given (docs/segmentation.md, "The crop's box from a
    first pass")."""
    import rgbddog.net.infer as infer
    calls, grown = [], infer.grown_boxes
    monkeypatch.setattr(infer, "grown_boxes", lambda masks, *a: calls.append(len(masks)) or grown(masks, *a))
    rec = read_recording(recording)
    fast = dict(refine="none", flip=False, scales=(1.0,))
    given = [rgbddog.predict(rec.depth_mm, rec.cam, rec.masks, grow_box=g, **fast) for g in (True, False)]
    assert np.array_equal(given[0].network_joints3d, given[1].network_joints3d) and calls == []
    found = rgbddog.predict(rec.depth_mm, rec.cam, None, grow_box=True, **fast)
    assert sum(calls) == len(found.frames) > 0
    rgbddog.predict(rec.depth_mm, rec.cam, None, grow_box=False, **fast)
    assert sum(calls) == len(found.frames)
