"""`rgbddog view`: one self-contained HTML file (no browser here; scripts/check_viewer.sh renders it)."""
import base64
import json
import re
import shutil

import numpy as np
import pytest

from rgbddog.body.skeleton import NUM_JOINTS
from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.io.joints_csv import read_joints3d
from rgbddog.viz.viewer import frame_points, viewer_html, write_viewer

MAX_BYTES = 2_000_000     # three.js ~0.67 MB + 8 frames of points and joints (~0.25 MB measured)


@pytest.fixture(scope="module")
def pred(recording, tmp_path_factory):
    import rgbddog
    out = tmp_path_factory.mktemp("pred")
    rgbddog.predict(recording, refine="none", flip=False, scales=(1.0,)).save(out)
    return out


def page_data(html: str) -> dict:
    m = re.search(r'<script id="rgbddog-data" type="application/json">(.*?)</script>', html, re.S)
    return json.loads(m.group(1))


def test_one_self_contained_file(pred, recording, tmp_path):
    out = write_viewer(pred, tmp_path / "viewer.html", recording=recording)
    assert [p.name for p in tmp_path.iterdir()] == ["viewer.html"]          # atomic: no temporary left
    html = out.read_text()
    assert out.stat().st_size < MAX_BYTES
    assert "@license" in html and "Copyright 2010-2023 Three.js Authors" in html and "SPDX-License-Identifier: MIT" in html
    tags = re.findall(r"<(?:script|link|img|iframe)\b[^>]*>", html, re.I)
    assert tags and not any(re.search(r"\b(?:src|href)\s*=", t, re.I) for t in tags), tags
    assert not re.search(r"""(?:src|href)\s*=\s*["']?https?:""", html, re.I)
    assert html.count("<script") == html.count("</script>") == 3                # data, three.js text, scene module
    frames, joints, scores = read_joints3d(pred / "joints3d.csv")
    d = page_data(html)
    assert d["frames"] == frames.tolist() and len(d["parents"]) == NUM_JOINTS
    j = np.frombuffer(base64.b64decode(d["joints"]), "<f4").reshape(-1, NUM_JOINTS, 3)
    np.testing.assert_allclose(j, joints, atol=1e-6)
    np.testing.assert_allclose(np.frombuffer(base64.b64decode(d["scores"]), "<f4").reshape(-1, NUM_JOINTS), scores, atol=1e-6)
    assert len(d["points"]["dog"]) == len(d["points"]["background"]) == len(frames) == 8
    for k, b in enumerate(d["points"]["dog"]):
        p = np.frombuffer(base64.b64decode(b), "<i2").reshape(-1, 3) / 1000.0
        assert len(p) > 200, k
        # the dog's points lie around its predicted joints
        assert np.linalg.norm(np.median(p, 0) - np.median(joints[k], 0)) < 0.25


def test_skeleton_only_without_recording(pred):
    d = page_data(viewer_html(pred))
    assert d["points"] is None and len(d["frames"]) == 8


def test_frame_points_subsamples():
    depth = np.full((60, 80), 2000, np.uint16)
    depth[:5] = 0
    mask = np.zeros((60, 80), bool)
    mask[20:40, 20:60] = True
    dog, bg = frame_points(depth, mask, type("C", (), dict(fx=100.0, fy=100.0, cx=40.0, cy=30.0))(), dog_points=100)
    assert dog.shape == (100, 3) and dog.dtype == np.int16 and (dog[:, 2] == 2000).all()
    assert 0 < len(bg) <= (60 // 8 + 1) * (80 // 8) and (bg[:, 2] == 2000).all()


def test_cli_writes_and_bad_inputs(pred, recording, tmp_path, capsys):
    out = tmp_path / "v.html"
    main(["view", str(pred), "--recording", str(recording), "--out", str(out)])
    assert out.is_file() and "wrote" in capsys.readouterr().out
    for args in (["view", str(tmp_path / "nothing"), "--out", str(tmp_path / "x.html")],     # no joints3d.csv
                 ["view", str(pred), "--out", str(tmp_path / "x.png")]):                      # wrong suffix
        with pytest.raises(SystemExit) as e:
            main(args)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("error:") and err.count("\n") == 1
    assert not (tmp_path / "x.html").exists() and not (tmp_path / "x.png").exists()


def test_recording_without_the_frames(pred, recording, tmp_path):
    rec = tmp_path / "rec"
    shutil.copytree(recording, rec)
    for sub in ("depth", "mask"):
        (rec / sub / "000005.png").unlink()
    with pytest.raises(InputError, match="lacks 1 of the 8"):
        viewer_html(pred, rec)
