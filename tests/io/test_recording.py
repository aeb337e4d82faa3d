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
