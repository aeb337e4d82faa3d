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
