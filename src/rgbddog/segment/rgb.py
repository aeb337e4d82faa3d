"""RGB masks: the dog found in each colour image by a user's ONNX segmentation model (onnxruntime,
pip install 'rgbddog[rgb]'), registered to the depth image through the calibration.

    seg = OnnxSegmenter("deeplabv3.onnx", class_index=12)      # 12: 'dog' in Pascal VOC's 21 classes
    rgb = RgbSegmenter(seg, src.cam, src.color_camera)         # src = open_recording(path, color=True)
    for f in src:
        mask, reason = rgb.mask(f)                             # (H, W) bool in the DEPTH image; reason "" or why not

The model: one input, 4-D, NCHW (or NHWC) float (float16) or uint8 RGB; its fixed height and width are
read from the model (dynamic ones: `input_size`, else the image's own size). Float inputs get
(pixel * scale - mean) / std, by default ImageNet's (torchvision's DeepLabV3 / FCN / LR-ASPP exports);
uint8 inputs get the raw pixels. Output: (1, C, H, W) scores (logits or probabilities: the dog is
where class_index wins the argmax), or one channel (1, 1, H, W), (1, H, W), (H, W): probabilities
(> threshold), logits (> logit(threshold)) or integer labels (== class_index, or > 0 without one).

Registration (`register_mask`): every depth reading is back-projected (depth camera, metres, OpenCV
axes), moved into the colour camera (R, t), projected with its intrinsics and lens distortion and
takes the colour mask's value at the nearest colour pixel (`camera.depth_to_color`). Readings the
colour camera cannot see, because a nearer surface hides them (the two cameras sit centimetres apart),
would take the hiding surface's label: a background strip beside the dog would become dog. They are
found with a depth buffer in the colour image and left out of the mask. docs/rgb_masks.md.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..camera import ColorCamera, Intrinsics, depth_rays, depth_to_color
from ..errors import InputError
from ..io.recording import depth_metres
from ..io.sensors import import_optional
from .segmenter import sigma_z

RGB_EXTRA = "pip install 'rgbddog[rgb]'"
#: ImageNet's per-channel mean and standard deviation of RGB in 0..1, what torchvision's models expect
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
#: 'dog' in common label sets (the class index to pass): Pascal VOC's 21 classes with background 0
#: (torchvision DeepLabV3 / FCN / LR-ASPP), COCO's 80 contiguous classes (YOLO, Detectron2), COCO's
#: category id (1-based with gaps, as some exports keep), COCO-stuff's 182 labels (0-based, id - 1)
DOG_CLASS = {"voc": 12, "coco80": 16, "coco_id": 18, "coco_stuff": 17}
#: an output whose last two sides differ more than this is no image (camera images are at most 32:9 wide):
#: a detector's (1, 116, 8400) boxes, say, not a (1, H, W) map
MAX_ASPECT = 4.0
_INPUT_TYPES = {"tensor(float)": np.float32, "tensor(float16)": np.float16, "tensor(uint8)": np.uint8}


def _one_line(e: Exception) -> str:
    text = str(e).strip().splitlines()
    return f"{e.__class__.__name__}: {text[-1][:140]}" if text else e.__class__.__name__


class OnnxSegmenter:
    """A user's ONNX segmentation model run on colour images (module docstring: inputs and outputs).

    model_path: the .onnx file; class_index: the class that is the dog (DOG_CLASS; needed for a
    multi-class output); mean, std: per-channel RGB normalisation of float inputs after x * scale
    (defaults ImageNet's, scale 1/255: pixels 0..1); input_size (W, H): for a model with dynamic height
    and width, the size to resize to (None: the image's own size); threshold: for a one-channel
    probability (or logit) output; threads: onnxruntime's intra-op threads (0: its default)."""

    def __init__(self, model_path, class_index: int | None = None, *, mean=IMAGENET_MEAN, std=IMAGENET_STD,
                 scale: float = 1.0 / 255.0, input_size: tuple[int, int] | None = None, threshold: float = 0.5,
                 threads: int = 0):
        ort = import_optional("onnxruntime", "an RGB segmentation model (--rgb-model)", RGB_EXTRA)
        path = Path(model_path)
        if not path.is_file():
            raise InputError(f"RGB model '{path}' not found: pass an ONNX segmentation model file (--rgb-model)")
        if not (0.0 < float(threshold) < 1.0):
            raise InputError(f"threshold {threshold} must lie between 0 and 1 (a probability)")
        self.mean = np.asarray(mean, dtype=np.float32).reshape(3)
        self.std = np.asarray(std, dtype=np.float32).reshape(3)
        if not (np.all(np.isfinite(self.std)) and np.all(self.std > 0)):
            raise InputError(f"std {tuple(std)} must be positive numbers, one per channel (R, G, B)")
        self.scale, self.threshold, self.class_index = float(scale), float(threshold), class_index
        self.input_size = None if input_size is None else (int(input_size[0]), int(input_size[1]))
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = int(threads)
        opts.log_severity_level = 3                      # errors only: onnxruntime's warnings are not ours
        providers = [p for p in ("CUDAExecutionProvider", "CPUExecutionProvider") if p in ort.get_available_providers()]
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=providers or None)
        except Exception as e:                           # onnxruntime raises its own Fail, InvalidProtobuf, ...
            raise InputError(f"'{path.name}' is not a loadable ONNX model ({_one_line(e)}): export the model "
                             "with torch.onnx.export (or the framework's ONNX exporter)") from None
        self.path = path
        self._input_layout(path)

    def _input_layout(self, path: Path) -> None:
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1:
            raise InputError(f"'{path.name}' has {len(inputs)} inputs ({', '.join(i.name for i in inputs)}): "
                             "an RGB segmentation model takes one image")
        inp = inputs[0]
        shape = list(inp.shape)
        if len(shape) != 4 or inp.type not in _INPUT_TYPES:
            raise InputError(f"'{path.name}' input '{inp.name}' is {inp.type} {shape}: expected a 4-D float or uint8 "
                             "image, (1, 3, H, W) or (1, H, W, 3)")
        if shape[1] == 3:
            self.layout, hw = "NCHW", shape[2:4]
        elif shape[3] == 3:
            self.layout, hw = "NHWC", shape[1:3]
        else:
            raise InputError(f"'{path.name}' input '{inp.name}' has shape {shape}: expected 3 colour channels, "
                             "(1, 3, H, W) or (1, H, W, 3)")
        self.input_name, self.input_dtype = inp.name, _INPUT_TYPES[inp.type]
        self.model_size = (hw[1], hw[0]) if all(isinstance(d, int) and d > 0 for d in hw) else None   # (W, H)
        self.output_name = outputs[0].name

    def predict(self, rgb: np.ndarray) -> np.ndarray:
        """(H_c, W_c, 3) uint8 RGB -> the (H_c, W_c) bool dog mask in the colour image. The image is resized
        (bilinear) to the model's input, the output mask back to the image (nearest)."""
        from PIL import Image
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
            raise InputError(f"colour image of shape {rgb.shape} ({rgb.dtype}): expected (H, W, 3) uint8 RGB")
        h, w = rgb.shape[:2]
        mw, mh = self.model_size or self.input_size or (w, h)
        x = rgb if (mw, mh) == (w, h) else np.asarray(Image.fromarray(rgb).resize((mw, mh), Image.BILINEAR))
        if self.input_dtype != np.uint8:
            x = ((x.astype(np.float32) * self.scale - self.mean) / self.std).astype(self.input_dtype)
        x = x[None] if self.layout == "NHWC" else np.ascontiguousarray(x.transpose(2, 0, 1))[None]
        try:
            out = self.session.run([self.output_name], {self.input_name: x})[0]
        except Exception as e:                           # a shape the model refuses, a broken graph
            raise InputError(f"'{self.path.name}' failed on a {mw}x{mh} image ({_one_line(e)})") from None
        m = self.output_mask(np.asarray(out))
        if m.shape != (h, w):
            m = np.asarray(Image.fromarray(m.astype(np.uint8) * 255).resize((w, h), Image.NEAREST)) > 127
        return m

    def output_mask(self, out: np.ndarray) -> np.ndarray:
        """The model's output -> (h, w) bool: (1, C, h, w) scores -> argmax == class_index; one channel
        (1, 1, h, w), (1, h, w) or (h, w) -> labels == class_index (> 0 without one) for integers,
        > threshold for probabilities in 0..1, > logit(threshold) for logits."""
        shape = out.shape
        h, w = shape[-2:] if out.ndim >= 2 else (0, 0)
        if out.ndim > 4 or min(h, w) < 1 or max(h, w) > MAX_ASPECT * min(h, w):
            raise InputError(f"'{self.path.name}' output of shape {shape} is not a segmentation map ((1, C, H, W) "
                             "scores or a (1, 1, H, W) mask): export a semantic segmentation model, or a detector "
                             "with its masks assembled into one image")
        if out.ndim == 4 and shape[0] == 1 and shape[1] > 1:
            c = self.class_index
            if c is None or not 0 <= int(c) < shape[1]:
                raise InputError(f"'{self.path.name}' outputs {shape[1]} classes: pass --rgb-class INDEX, the dog's "
                                 f"class (0..{shape[1] - 1}; 'dog' is {DOG_CLASS['voc']} in Pascal VOC, "
                                 f"{DOG_CLASS['coco80']} in COCO's 80 classes)")
            return np.argmax(out[0], axis=0) == int(c)
        if out.ndim == 4 and shape[:2] == (1, 1):
            m = out[0, 0]
        elif out.ndim == 3 and shape[0] == 1:
            m = out[0]
        elif out.ndim == 2:
            m = out
        else:
            raise InputError(f"'{self.path.name}' output of shape {shape} is not a segmentation map ((1, C, H, W) "
                             "scores or a (1, 1, H, W) mask): export a semantic segmentation model, or a detector "
                             "with its masks assembled into one image")
        if m.dtype == bool:
            return m
        if np.issubdtype(m.dtype, np.integer):
            return m == int(self.class_index) if self.class_index is not None else m > 0
        m = m.astype(np.float32)
        lo, hi = float(np.nanmin(m)), float(np.nanmax(m))
        if lo >= 0.0 and hi <= 1.0:
            return m > self.threshold
        return m > math.log(self.threshold / (1.0 - self.threshold))


def occlusion_cell(cam: Intrinsics, color: ColorCamera) -> int:
    """Side (colour pixels) of the depth buffer's cells: the spacing of neighbouring depth readings seen in
    the colour image (the ratio of focal lengths), so that a surface's readings fill its cells."""
    return max(1, int(math.ceil(color.cam.fx / cam.fx)))


def register_mask(color_mask: np.ndarray, depth: np.ndarray, cam: Intrinsics, color: ColorCamera,
                  occlusion: bool = True, rays: np.ndarray | None = None) -> np.ndarray:
    """A dog mask in the colour image -> the (H, W) bool mask in the depth image. color_mask (H_c, W_c)
    bool of the colour camera `color`; depth (H, W) uint16 mm or float metres (0 = no reading) of the
    pinhole depth camera `cam`; rays: `camera.depth_rays(cam)`, computed once per recording.

    Each reading takes the colour mask's value at the nearest colour pixel it projects to
    (`camera.depth_to_color`); readings off the colour image are not the dog. occlusion: readings hidden
    from the colour camera by a nearer surface are not the dog either: the colour image shows the
    surface in front. Hidden: farther along the colour camera's axis than the nearest reading within one
    cell (`occlusion_cell`, 3x3 cells round it) by more than that surface could recede over 3 cells
    (a surface at up to 76 degrees, tan = 4) plus 4 sigma of depth noise (`segmenter.sigma_z`)."""
    color_mask = np.asarray(color_mask, dtype=bool)
    c = color.cam
    if color_mask.shape != (c.height, c.width):
        raise InputError(f"colour mask is {color_mask.shape[1]}x{color_mask.shape[0]} but the colour camera is "
                         f"{c.width}x{c.height}")
    depth_m = depth_metres(np.asarray(depth))
    if depth_m.shape != (cam.height, cam.width):
        raise InputError(f"depth is {depth_m.shape[1]}x{depth_m.shape[0]} but the depth camera is "
                         f"{cam.width}x{cam.height}")
    pix, cpix, zc = depth_to_color(depth_m, cam, color, rays)
    dog = color_mask.reshape(-1)[cpix]
    if occlusion and dog.any():
        from scipy.ndimage import minimum_filter
        s = occlusion_cell(cam, color)
        gw, gh = -(-c.width // s), -(-c.height // s)
        cell = (cpix // c.width // s) * gw + (cpix % c.width) // s
        zbuf = np.full(gh * gw, np.inf)
        np.minimum.at(zbuf, cell, zc)
        near = minimum_filter(zbuf.reshape(gh, gw), size=3, mode="nearest").reshape(-1)[cell]
        tol = 4.0 * 3 * s * near / c.fx + 4.0 * sigma_z(near)
        dog &= zc <= near + tol
    out = np.zeros(cam.height * cam.width, bool)
    out[pix[dog]] = True
    return out.reshape(cam.height, cam.width)


class RgbSegmenter:
    """Dog masks in the depth image from each frame's colour image: an OnnxSegmenter's colour mask,
    registered to depth (`register_mask`). cam: the depth camera (a FrameSource's `cam`); color: its
    `color_camera`. `mask(frame)` -> ((H, W) bool, reason: "" or why no dog was found), like
    `segmenter.Segmenter.mask`."""

    def __init__(self, segmenter: OnnxSegmenter, cam: Intrinsics, color: ColorCamera | None,
                 occlusion: bool = True):
        if color is None:
            raise InputError("the recording has no colour camera: open it with colour (open_recording(..., "
                             "color=True)) or pass --color-camera FILE")
        self.segmenter, self.cam, self.color, self.occlusion = segmenter, cam, color, occlusion
        self._rays = depth_rays(cam)

    def mask(self, frame) -> tuple[np.ndarray, str]:
        """One `io.sensors.Frame` (with its colour image) -> (dog mask (H, W) bool in its depth image, reason)."""
        empty = np.zeros((self.cam.height, self.cam.width), bool)
        if frame.color is None:
            return empty, "no colour image for this frame"
        cmask = self.segmenter.predict(frame.color)
        if not cmask.any():
            which = "" if self.segmenter.class_index is None else f" (class {self.segmenter.class_index})"
            return empty, f"the RGB model found no dog{which} in the colour image"
        m = register_mask(cmask, frame.depth_mm, self.cam, self.color, self.occlusion, self._rays)
        if not m.any():
            return m, "the dog in the colour image has no depth readings (out of range, or outside the depth view)"
        return m, ""
