import json

import numpy as np
import pytest
from PIL import Image

from rgbddog.errors import InputError
from rgbddog.io.recording import frame_number, list_frames, read_depth_png


def test_depth_png_checks(tmp_path):
    good = tmp_path / "000007.png"
    Image.fromarray(np.full((4, 5), 1500, np.uint16)).save(good)
    assert np.allclose(read_depth_png(good), 1.5)
    Image.fromarray(np.full((4, 5), 100, np.uint8)).save(tmp_path / "8bit.png")
    Image.fromarray(np.zeros((4, 5, 3), np.uint8)).save(tmp_path / "rgb.png")
    with pytest.raises(InputError, match="16-bit"):
        read_depth_png(tmp_path / "8bit.png")
    with pytest.raises(InputError, match="channels"):
        read_depth_png(tmp_path / "rgb.png")
    (tmp_path / "junk.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match="not a readable image"):
        read_depth_png(tmp_path / "junk.png")
    assert frame_number(tmp_path / "00_00000123.png") == 123


def test_listing_a_folder_needs_intrinsics(tmp_path):
    (tmp_path / "depth").mkdir()
    Image.fromarray(np.full((424, 512), 1500, np.uint16)).save(tmp_path / "depth" / "000002.png")
    with pytest.raises(InputError, match="intrinsics"):
        list_frames(tmp_path)
    with pytest.raises(InputError, match="--intrinsics"):
        list_frames(tmp_path / "depth" / "000002.png")
    (tmp_path / "intrinsics.json").write_text(json.dumps(dict(width=512, height=424, fx=365, fy=365, cx=256, cy=212)))
    c, frames = list_frames(tmp_path)
    assert c.width == 512 and [f.frame for f in frames] == [2] and frames[0].mask is None


def test_the_frame_rate_travels_in_intrinsics_json(tmp_path, recording):
    from rgbddog.camera import KINECT_V2
    from rgbddog.io.recording import read_recording, recording_fps, write_intrinsics
    assert read_recording(recording).fps == 2.0           # the 10 fps sample rendered with --frames 0:40:5
    assert json.loads((recording / "intrinsics.json").read_text())["fps"] == 2.0
    write_intrinsics(tmp_path, KINECT_V2)
    assert recording_fps(tmp_path) is None and recording_fps(tmp_path / "000001.png") is None
    write_intrinsics(tmp_path, KINECT_V2, fps=29.97)
    assert recording_fps(tmp_path) == 29.97
    d = json.loads((tmp_path / "intrinsics.json").read_text()) | {"fps": "fast"}
    (tmp_path / "intrinsics.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match="fps must be a number > 0"):
        recording_fps(tmp_path)


# ---------------------------------------------------------------- frame sources (issue 16 items 1 and 3)

SMALL = dict(width=64, height=48, fx=60.0, fy=60.0, cx=31.5, cy=23.5)


def small_folder(tmp_path, names=("000000.png", "000001.png", "000002.png"), mm=1500):
    (tmp_path / "depth").mkdir(exist_ok=True)
    (tmp_path / "intrinsics.json").write_text(json.dumps(SMALL | {"fps": 15}))
    rng = np.random.default_rng(0)
    frames = {}
    for name in names:
        d = rng.integers(mm - 200, mm + 200, (48, 64)).astype(np.uint16)
        Image.fromarray(d).save(tmp_path / "depth" / name)
        frames[name] = d
    return frames


def test_open_recording_is_lazy_and_read_recording_materialises_it(tmp_path):
    from rgbddog.io.recording import FrameSource, open_recording, read_recording
    frames = small_folder(tmp_path)
    (tmp_path / "mask").mkdir()
    Image.fromarray(np.full((48, 64), 255, np.uint8)).save(tmp_path / "mask" / "000001.png")
    src = open_recording(tmp_path)
    assert isinstance(src, FrameSource) and len(src) == 3 and src.fps == 15.0 and src.distortion is None
    it = iter(src)
    first = next(it)
    assert first.frame == 0 and first.timestamp is None and first.mask is None
    assert first.depth_mm.dtype == np.uint16 and (first.depth_mm == frames["000000.png"]).all()
    rest = list(it)
    assert [f.frame for f in rest] == [1, 2] and rest[0].mask.all() and src.skipped == []
    rec = read_recording(tmp_path)
    assert rec.frames.tolist() == [0, 1, 2] and rec.has_mask.tolist() == [False, True, False]
    assert (rec.depth_mm[2] == frames["000002.png"]).all() and rec.fps == 15.0 and rec.timestamps is None


def test_tiff_and_npy_frames(tmp_path):
    from rgbddog.io.recording import read_recording
    d = np.random.default_rng(1).integers(1000, 3000, (48, 64)).astype(np.uint16)
    (tmp_path / "depth").mkdir()
    (tmp_path / "intrinsics.json").write_text(json.dumps(SMALL))
    Image.fromarray(d).save(tmp_path / "depth" / "000000.tif")                        # 16-bit TIFF, mm
    Image.fromarray(d.astype(np.float32) / 1000).save(tmp_path / "depth" / "000001.tiff")   # float TIFF, m
    np.save(tmp_path / "depth" / "000002.npy", d)                                     # uint16 .npy, mm
    np.save(tmp_path / "depth" / "000003.npy", d.astype(np.float64) / 1000)           # float .npy, m
    np.save(tmp_path / "depth" / "000004.npy", np.array([{"a": 1}], dtype=object))   # pickled: refused
    rec = read_recording(tmp_path)
    assert rec.frames.tolist() == [0, 1, 2, 3]
    assert all((f == d).all() for f in rec.depth_mm)                                 # rounded to the mm
    assert rec.skipped[0][0] == 4 and "not a readable .npy" in rec.skipped[0][1]


def test_depth_scale_converts_and_implausible_units_are_refused(tmp_path):
    from rgbddog.io.recording import read_recording
    from rgbddog.io.sensors import depth_to_mm
    (tmp_path / "depth").mkdir()
    (tmp_path / "intrinsics.json").write_text(json.dumps(SMALL))
    d = np.random.default_rng(2).integers(1000, 3000, (48, 64)).astype(np.uint16)
    for k in range(3):                                     # a D405-style recording: units of 0.1 mm
        Image.fromarray(d * 10).save(tmp_path / "depth" / f"{k:06d}.png")
    with pytest.raises(InputError, match=r"median depth 2\d.\d* m .*--depth-scale 0.0001 ") as e:
        read_recording(tmp_path)
    assert "\n" not in str(e.value)
    assert (read_recording(tmp_path, depth_scale=0.0001).depth_mm == d).all()
    for k in range(3):                                     # float millimetres mistaken for metres
        np.save(tmp_path / "depth" / f"{k:06d}.npy", d.astype(np.float32))
        (tmp_path / "depth" / f"{k:06d}.png").unlink()
    with pytest.raises(InputError, match="not in metres.*--depth-scale 0.001 "):
        read_recording(tmp_path)
    with pytest.raises(InputError, match="depth scale"):
        read_recording(tmp_path, depth_scale=-1)
    # rounding to the nearest mm; no reading for <= 0, non-finite and beyond 65.535 m (not clipped)
    raw = np.array([[0.0004, 0.0006, 1.2344, 1.2346], [-1.0, np.nan, np.inf, 70.0]])
    assert depth_to_mm(raw).tolist() == [[0, 1, 1234, 1235], [0, 0, 0, 0]]


def test_duplicate_frame_numbers_need_a_camera(tmp_path):
    from rgbddog.io.recording import read_recording
    frames = small_folder(tmp_path, ("cam0_000000.png", "cam0_000001.png", "cam1_000000.png", "cam1_000001.png"))
    with pytest.raises(InputError, match=r"'cam0_000000.png' and 'cam1_000000.png' are both frame 0.*--camera 'cam0'"):
        read_recording(tmp_path)
    rec = read_recording(tmp_path, camera="cam1")
    assert rec.frames.tolist() == [0, 1] and (rec.depth_mm[1] == frames["cam1_000001.png"]).all()
    with pytest.raises(InputError, match="'cam0', 'cam1'"):
        read_recording(tmp_path, camera="cam2")


def _png_claiming(tmp_path, name, w, h):
    """A small PNG whose header claims w x h (the CRC fixed, the pixel data left as it was)."""
    import struct
    import zlib
    path = tmp_path / "depth" / name
    Image.fromarray(np.full((48, 64), 1500, np.uint16)).save(path)
    b = bytearray(path.read_bytes())
    b[16:24] = struct.pack(">II", w, h)
    b[29:33] = struct.pack(">I", zlib.crc32(bytes(b[12:29])))
    path.write_bytes(bytes(b))


def test_bad_frames_are_skipped_and_the_sequence_goes_on(tmp_path):
    from rgbddog.io.recording import open_recording
    small_folder(tmp_path, ("000000.png", "000004.png"))
    _png_claiming(tmp_path, "000001.png", 30000, 30000)              # a decompression bomb
    _png_claiming(tmp_path, "000002.png", 1000, 1000)                # too big for the camera: not decoded
    good = (tmp_path / "depth" / "000000.png").read_bytes()
    (tmp_path / "depth" / "000003.png").write_bytes(good[:len(good) // 2])   # truncated
    src = open_recording(tmp_path)
    assert [f.frame for f in src] == [0, 4]
    reasons = dict(src.skipped)
    assert sorted(reasons) == [1, 2, 3]
    assert "DecompressionBombError" in reasons[1]
    assert "image is 1000x1000 but the intrinsics say 64x48" in reasons[2]
    assert "truncated or corrupt" in reasons[3]
    assert [f.frame for f in src] == [0, 4] and len(src.skipped) == 3       # a second pass starts afresh


def test_a_camera_file_with_distortion_undistorts_the_folder(tmp_path):
    pytest.importorskip("yaml")
    from rgbddog.io.recording import open_recording
    frames = small_folder(tmp_path)
    (tmp_path / "ros.yaml").write_text(
        "image_width: 64\nimage_height: 48\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [60, 0, 31.5, 0, 60, 23.5, 0, 0, 1]\ndistortion_model: plumb_bob\n"
        "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.3, 0.05, 0, 0, 0]\n")
    src = open_recording(tmp_path, intrinsics=tmp_path / "ros.yaml")
    assert src.distortion.model == "opencv" and src.distortion.coeffs[:2] == (-0.3, 0.05)
    f = next(iter(src))
    assert f.depth_mm[23, 31] == frames["000000.png"][23, 31]            # the centre does not move
    assert (f.depth_mm != frames["000000.png"]).mean() > 0.5              # the rest is resampled
