"""RGB masks (segment.rgb): a tiny ONNX model built here with onnx.helper (a 1x1 convolution scoring
'red minus green' after ImageNet normalisation), run on colour images ray-cast from a scene with a known
depth -> colour offset, registered to the depth image and compared with the depth pixels that see the
'dog' (a box 2 m away in front of a wall at 4 m). Skipped without onnx / onnxruntime (pip install
'rgbddog[rgb]', onnx for the tests)."""
import json

import numpy as np
import pytest

from rgbddog.camera import ColorCamera, Distortion, Intrinsics, depth_rays, depth_to_color, rigid_transform
from rgbddog.errors import InputError
from rgbddog.segment.rgb import IMAGENET_MEAN, IMAGENET_STD, OnnxSegmenter, RgbSegmenter, register_mask

DEPTH_CAM = Intrinsics(160, 120, 150.0, 150.0, 79.5, 59.5)
COLOR_CAM = Intrinsics(320, 240, 290.0, 290.0, 161.0, 118.0)
BOX = (-0.3, 0.3, -0.2, 0.25, 2.0)            # the dog: x0, x1, y0, y1 (m) of a face at z (m), depth camera frame
WALL_Z = 4.0
RED, GREY = (220, 30, 30), (100, 100, 100)


def rot_y(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def color_camera(t=(0.10, 0.01, 0.0), deg=2.0, cam=COLOR_CAM):
    return ColorCamera(cam, None, *rigid_transform(rot_y(deg), t))


def scene_depth_mm(cam=DEPTH_CAM):
    """Depth (mm) of the box in front of the wall and the box's pixels, from the depth camera."""
    rays = depth_rays(cam)
    x0, x1, y0, y1, z = BOX
    box = (rays[..., 0] * z >= x0) & (rays[..., 0] * z <= x1) & (rays[..., 1] * z >= y0) & (rays[..., 1] * z <= y1)
    return np.where(box, z * 1000, WALL_Z * 1000).astype(np.uint16), box


def scene_color(cc: ColorCamera):
    """The colour image the colour camera sees (pinhole, ray-cast): red box, grey wall."""
    c = cc.cam
    v, u = np.mgrid[0:c.height, 0:c.width].astype(np.float64)
    d_c = np.stack([(u - c.cx) / c.fx, (v - c.cy) / c.fy, np.ones_like(u)], -1)
    R, t = cc.rotation, cc.translation
    d = d_c @ R                                   # R^T d_c: the rays in the depth frame
    o = -R.T @ t                                  # the colour camera's centre in the depth frame
    x0, x1, y0, y1, z = BOX
    s = (z - o[2]) / d[..., 2]
    px, py = o[0] + s * d[..., 0], o[1] + s * d[..., 1]
    box = (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
    img = np.empty((c.height, c.width, 3), np.uint8)
    img[:] = GREY
    img[box] = RED
    return img, box


def red_model(path, size=None, classes=1):
    """A 1x1 convolution: score = R' - G' - 1 of the normalised image (red box > 0, grey wall < 0). size (W, H):
    a fixed input size (None: dynamic); classes 2: (background = 0, dog = the score) scores."""
    onnx = pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    from onnx import TensorProto, helper
    hw = [size[1], size[0]] if size else ["h", "w"]
    w = np.zeros((classes, 3, 1, 1), np.float32)
    w[-1, 0], w[-1, 1] = 1.0, -1.0
    b = np.zeros(classes, np.float32)
    b[-1] = -1.0
    graph = helper.make_graph(
        [helper.make_node("Conv", ["image", "w", "b"], ["scores"])], "red",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, *hw])],
        [helper.make_tensor_value_info("scores", TensorProto.FLOAT, [1, classes, *hw])],
        [helper.make_tensor("w", TensorProto.FLOAT, w.shape, w.reshape(-1)),
         helper.make_tensor("b", TensorProto.FLOAT, b.shape, b)])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def agreement(a, b):
    return float((a == b).mean()), float((a & b).sum() / max((a | b).sum(), 1))


def test_depth_to_color_matches_opencv():
    cv2 = pytest.importorskip("cv2")
    dist = Distortion("opencv", (0.08, -0.03, 1e-3, -5e-4, 0.004, 0.0, 0.0, 0.0))
    cc = ColorCamera(COLOR_CAM, dist, *rigid_transform(rot_y(3.0) @ np.array(
        [[1, 0, 0], [0, np.cos(0.02), -np.sin(0.02)], [0, np.sin(0.02), np.cos(0.02)]]), (0.03, -0.004, 0.002)))
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 5.0, (DEPTH_CAM.height, DEPTH_CAM.width))
    pix, cpix, zc = depth_to_color(depth, DEPTH_CAM, cc)
    rays = depth_rays(DEPTH_CAM).reshape(-1, 2)[pix]
    z = depth.reshape(-1)[pix]
    pts = np.stack([rays[:, 0] * z, rays[:, 1] * z, z], -1)
    uv, _ = cv2.projectPoints(pts, cv2.Rodrigues(cc.rotation)[0], cc.translation, COLOR_CAM.K, np.array(dist.coeffs))
    uv = np.floor(uv.reshape(-1, 2) + 0.5).astype(int)
    assert len(pix) > 0.8 * depth.size
    assert (cpix == uv[:, 1] * COLOR_CAM.width + uv[:, 0]).mean() > 0.999          # float rounding at .5 only
    assert np.allclose(zc, (pts @ cc.rotation.T + cc.translation)[:, 2])


def test_registered_mask_equals_the_depth_pixels_of_the_dog(tmp_path):
    cc = color_camera()
    depth, box = scene_depth_mm()
    img, cbox = scene_color(cc)
    seg = OnnxSegmenter(red_model(tmp_path / "red.onnx"))             # dynamic size, one logit channel
    cmask = seg.predict(img)
    assert (cmask == cbox).all()
    got = register_mask(cmask, depth, DEPTH_CAM, cc)
    acc, iou = agreement(got, box)
    assert acc > 0.99 and iou > 0.97, (acc, iou)
    # without the occlusion test, the wall strip the box hides from the colour camera becomes dog
    loose = register_mask(cmask, depth, DEPTH_CAM, cc, occlusion=False)
    halo = loose & ~box
    assert halo.sum() > 2 * (got & ~box).sum() + 50
    assert (depth[halo] == WALL_Z * 1000).all()
    # float metres give the same mask; a reading nobody sees (0) is never the dog
    assert (register_mask(cmask, depth / 1000.0, DEPTH_CAM, cc) == got).all()
    holes = depth.copy()
    holes[::2] = 0
    assert not register_mask(cmask, holes, DEPTH_CAM, cc)[::2].any()


def test_fixed_size_multiclass_model_and_the_segmenter(tmp_path):
    from rgbddog.io.sensors import Frame
    cc = color_camera(t=(-0.05, 0.0, 0.01), deg=-1.5)
    depth, box = scene_depth_mm()
    img, cbox = scene_color(cc)
    path = red_model(tmp_path / "red2.onnx", size=(160, 120), classes=2)
    with pytest.raises(InputError, match=r"outputs 2 classes: pass --rgb-class"):
        OnnxSegmenter(path).predict(img)
    seg = OnnxSegmenter(path, class_index=1)
    assert seg.model_size == (160, 120) and seg.layout == "NCHW"
    cmask = seg.predict(img)                                          # resized to 160x120 and back
    assert cmask.shape == cbox.shape and (cmask == cbox).mean() > 0.98
    rgb = RgbSegmenter(seg, DEPTH_CAM, cc)
    m, reason = rgb.mask(Frame(0, None, depth, None, img))
    acc, iou = agreement(m, box)
    assert reason == "" and acc > 0.99 and iou > 0.95, (acc, iou)
    m, reason = rgb.mask(Frame(1, None, depth, None, None))
    assert not m.any() and reason == "no colour image for this frame"
    grey = np.full_like(img, 100)
    assert "found no dog" in rgb.mask(Frame(2, None, depth, None, grey))[1]


def test_mask_and_label_outputs(tmp_path):
    seg = OnnxSegmenter(red_model(tmp_path / "r.onnx"))
    probs = np.array([[[[0.2, 0.7], [0.5, 0.9]]]], np.float32)
    assert seg.output_mask(probs).tolist() == [[False, True], [False, True]]
    assert seg.output_mask(np.array([[[-1.0, 2.0]]], np.float32)).tolist() == [[False, True]]
    labels = np.array([[0, 12, 3]], np.int64)
    assert seg.output_mask(labels).tolist() == [[False, True, True]]
    seg.class_index = 12
    assert seg.output_mask(labels).tolist() == [[False, True, False]]
    with pytest.raises(InputError, match="not a segmentation map"):
        seg.output_mask(np.zeros((1, 116, 8400), np.float32))       # a YOLO-seg head, not a mask


def test_bad_model_files_and_options(tmp_path):
    pytest.importorskip("onnxruntime")
    (tmp_path / "junk.onnx").write_bytes(b"not a model at all")
    with pytest.raises(InputError, match=r"'junk.onnx' is not a loadable ONNX model \(") as e:
        OnnxSegmenter(tmp_path / "junk.onnx")
    assert "\n" not in str(e.value)
    with pytest.raises(InputError, match="not found"):
        OnnxSegmenter(tmp_path / "missing.onnx")
    with pytest.raises(InputError, match="std"):
        OnnxSegmenter(red_model(tmp_path / "r.onnx"), std=(0.2, 0.0, 0.2))
    with pytest.raises(InputError, match="no colour camera"):
        RgbSegmenter(OnnxSegmenter(tmp_path / "r.onnx"), DEPTH_CAM, None)
    assert IMAGENET_MEAN == (0.485, 0.456, 0.406) and IMAGENET_STD == (0.229, 0.224, 0.225)


def test_missing_onnxruntime_names_the_extra(monkeypatch, tmp_path):
    import importlib
    real = importlib.import_module

    def no_ort(name, *a, **k):
        if name.split(".")[0] == "onnxruntime":
            raise ImportError(name)
        return real(name, *a, **k)
    monkeypatch.setattr(importlib, "import_module", no_ort)
    (tmp_path / "m.onnx").write_bytes(b"")
    with pytest.raises(InputError, match=r"needs the 'onnxruntime' package: pip install 'rgbddog\[rgb\]'"):
        OnnxSegmenter(tmp_path / "m.onnx")


def test_folder_recording_with_color_end_to_end(tmp_path):
    """A folder with color/ and color_camera.json, read with colour and segmented from it."""
    from PIL import Image
    from rgbddog.io.recording import depth_png, open_recording
    cc = color_camera()
    depth, box = scene_depth_mm()
    img, _ = scene_color(cc)
    for sub in ("depth", "color"):
        (tmp_path / sub).mkdir()
    for k in range(2):
        (tmp_path / "depth" / f"{k:06d}.png").write_bytes(depth_png(depth / 1000.0))
    Image.fromarray(img).save(tmp_path / "color" / "000000.png")
    (tmp_path / "intrinsics.json").write_text(json.dumps(dict(width=160, height=120, fx=150.0, fy=150.0,
                                                              cx=79.5, cy=59.5)))
    (tmp_path / "color_camera.json").write_text(json.dumps(dict(
        width=320, height=240, fx=290.0, fy=290.0, cx=161.0, cy=118.0,
        R_depth_to_color=np.asarray(cc.R).reshape(3, 3).tolist(), t_depth_to_color=list(cc.t))))
    src = open_recording(tmp_path, color=True)
    rgb = RgbSegmenter(OnnxSegmenter(red_model(tmp_path / "red.onnx")), src.cam, src.color_camera)
    frames = list(src)
    assert [f.color is None for f in frames] == [False, True]
    m, reason = rgb.mask(frames[0])
    acc, iou = agreement(m, box)
    assert reason == "" and acc > 0.99 and iou > 0.97, (acc, iou)


def test_segment_and_predict_take_an_rgb_model(tmp_path, capsys):
    """`rgbddog segment --rgb-model` and `rgbddog.predict(rgb_model=...)`: the registered masks are the ones
    written and used; a colour image without the dog skips its frame with the model's reason."""
    from PIL import Image
    from rgbddog.cli import main
    from rgbddog.io.recording import depth_png, open_recording, read_mask_png
    import rgbddog
    cc = color_camera()
    depth, box = scene_depth_mm()
    img, _ = scene_color(cc)
    rec = tmp_path / "rec"
    for sub in ("depth", "color"):
        (rec / sub).mkdir(parents=True)
    for k in range(2):
        (rec / "depth" / f"{k:06d}.png").write_bytes(depth_png(depth / 1000.0))
    Image.fromarray(img).save(rec / "color" / "000000.png")
    Image.fromarray(np.full_like(img, 100)).save(rec / "color" / "000001.png")      # grey: no dog
    (rec / "intrinsics.json").write_text(json.dumps(dict(width=160, height=120, fx=150.0, fy=150.0, cx=79.5, cy=59.5)))
    (rec / "color_camera.json").write_text(json.dumps(dict(
        width=320, height=240, fx=290.0, fy=290.0, cx=161.0, cy=118.0,
        R_depth_to_color=np.asarray(cc.R).reshape(3, 3).tolist(), t_depth_to_color=list(cc.t))))
    model = red_model(tmp_path / "red.onnx")
    src = open_recording(rec, color=True)
    expected, _ = RgbSegmenter(OnnxSegmenter(model), src.cam, src.color_camera).mask(next(iter(src)))
    main(["segment", str(rec), "--out", str(tmp_path / "seg"), "--rgb-model", str(model)])
    assert (read_mask_png(tmp_path / "seg" / "mask" / "000000.png", (120, 160)) == expected).all()
    summary = json.loads((tmp_path / "seg" / "summary.json").read_text())
    assert summary["method"] == "rgb" and summary["found"] == 1
    assert "RGB model found no dog" in (tmp_path / "seg" / "skipped.csv").read_text()
    pred = rgbddog.predict(rec, rgb_model=model, refine="none", flip=False, scales=(1.0,), frame="camera")
    assert pred.frames.tolist() == [0] and (pred.masks[0].unpack() == expected).all()
    assert pred.skipped[0][0] == 1 and "RGB model found no dog" in pred.skipped[0][1]
    with pytest.raises(InputError, match="needs a recording with colour images"):
        rgbddog.predict(depth[None], src.cam, rgb_model=model)
    with pytest.raises(SystemExit) as stop:
        main(["segment", str(rec), "--out", str(tmp_path / "seg2"), "--rgb-model", str(model), "--method", "floor"])
    assert stop.value.code == 2 and "--rgb-model replaces the depth methods" in capsys.readouterr().err
